"""Benchmark: capture-to-browser latency and 20 WebSocket viewers of ``/api/ws/live`` at once.

The service runs as ``vergecal serve`` in its own process (as in production) on the simulated
tank in water, with the rig's true refractive calibration active in a temporary store, so every
pair is rectified, matched, coloured and turned into a cloud. The viewers are WebSocket clients
in this process (one thread each), reading every message and decoding nothing.

1. latency: one viewer; for each frame, the time from the left image's capture stamp
   (``header["time"]``, the camera thread's ``time.time()``) to the whole frame (header and its
   JPEGs) having arrived here, beside the pipeline's own processing time (``total_ms``);
2. fan-out: N viewers (default 20) for the same span; the frames each received per second against
   the results the pipeline produced in that span (``/api/live/status`` before and after), and
   the pipeline's rate with N viewers against its rate with one (measured before and after: the
   machine's load drifts), and the CPU the viewers themselves took here (on a small machine they
   compete with the service for the cores).

    .venv/bin/python bench/live_stream.py [--viewers 20] [--seconds 20] [--scale 0.25] [--fps 5]
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
from live_pipeline import water_doc_from_truth  # bench/ is on sys.path when run as a script
from websockets.sync.client import connect

from calib_store import versions
from calib_store.db import open_store
from hw.sim import SimRig

PASSWORD = "bench-admin-pw"
START_TIMEOUT_S = 90.0
GRACE_S = 5.0
"""Viewers keep reading this long after the span, for the frames produced inside it, s."""


@dataclass
class Viewer:
    """What one WebSocket client saw.

    Attributes:
        indices: the result index of each frame received whole.
        latencies_ms: capture stamp to the frame's last image received, per frame.
        pipeline_ms: the pipeline's processing time of each frame.
        missed: the server's count of frames this client missed, at its last frame.
        bytes: bytes received.
    """

    indices: list[int] = field(default_factory=list)
    latencies_ms: list[float] = field(default_factory=list)
    pipeline_ms: list[float] = field(default_factory=list)
    missed: int = 0
    bytes: int = 0


@dataclass
class Span:
    """When the viewers start counting (``start`` set) and stop (monotonic ``until``, s)."""

    start: threading.Event = field(default_factory=threading.Event)
    until: float = 0.0


def watch(url: str, span: Span, viewer: Viewer) -> None:
    """Receive frames from ``url`` into ``viewer`` during ``span``."""
    with connect(url, open_timeout=60, max_size=None) as ws:
        ws.recv(timeout=60)  # hello
        span.start.wait()
        until = span.until + GRACE_S  # frames produced in the span may arrive a bit later
        header: dict[str, Any] | None = None
        pending = 0
        while time.monotonic() < until:
            try:
                message = ws.recv(timeout=max(until - time.monotonic(), 0.01))
            except TimeoutError:
                break
            viewer.bytes += len(message)
            if isinstance(message, str):
                header, pending = json.loads(message), 0
                pending = len(header["images"])
                continue
            pending -= 1
            if header is not None and pending == 0:
                viewer.indices.append(header["index"])
                viewer.latencies_ms.append(1000.0 * (time.time() - header["time"]))
                viewer.pipeline_ms.append(header["total_ms"])
                viewer.missed = header["client"]["missed"]


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid`` so far, seconds (Linux ``/proc``)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def last_index(client: httpx.Client, headers: dict[str, str]) -> int:
    """The index of the pipeline's newest result (they count 1, 2, 3, ...)."""
    last = client.get("/api/live/status", headers=headers).json()["last"]
    return 0 if last is None else int(last["index"])


@dataclass(frozen=True)
class Phase:
    """One span of viewing.

    Attributes:
        viewers: each with only the frames the pipeline produced during the span.
        rate: the pipeline's results per second.
        server_cpu_ms: the service process's CPU per result, ms (the cloud worker child's not in).
        viewers_cpu: this process's CPU (the viewers), cores.
    """

    viewers: list[Viewer]
    rate: float
    server_cpu_ms: float
    viewers_cpu: float


def run_viewers(
    base: str,
    token: str,
    client: httpx.Client,
    headers: dict[str, str],
    n: int,
    seconds: float,
    *,
    server: int,
) -> Phase:
    """N viewers for ``seconds``.

    Args:
        server: the service's process id.
    """
    url = base.replace("http://", "ws://") + f"/api/ws/live?token={token}"
    viewers = [Viewer() for _ in range(n)]
    span = Span()
    threads = [
        threading.Thread(target=watch, args=(url, span, viewer), daemon=True) for viewer in viewers
    ]
    for thread in threads:
        thread.start()
    time.sleep(2.0)  # connections and hellos
    before, t0 = last_index(client, headers), time.monotonic()
    span.until = t0 + seconds
    span.start.set()
    cpu0, server0 = time.process_time(), cpu_seconds(server)
    time.sleep(seconds)
    after, t1 = last_index(client, headers), time.monotonic()
    cpu, server_cpu = time.process_time() - cpu0, cpu_seconds(server) - server0
    for thread in threads:
        thread.join(GRACE_S + 60.0)
    for viewer in viewers:
        inside = [k for k, i in enumerate(viewer.indices) if before < i <= after]
        viewer.indices = [viewer.indices[k] for k in inside]
        viewer.latencies_ms = [viewer.latencies_ms[k] for k in inside]
        viewer.pipeline_ms = [viewer.pipeline_ms[k] for k in inside]
    return Phase(
        viewers,
        (after - before) / (t1 - t0),
        1000.0 * server_cpu / max(after - before, 1),
        cpu / (t1 - t0),
    )


def percentile(values: list[float], q: float) -> float:
    """The ``q`` quantile (0-1) of ``values``."""
    ordered = sorted(values)
    return ordered[min(int(q * len(ordered)), len(ordered) - 1)]


def main() -> int:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--viewers", type=int, default=20)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--scale", type=float, default=0.25, help="simulated image scale")
    parser.add_argument("--fps", type=float, default=5.0, help="simulated camera rate")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "var"
        store = open_store(data)
        truth = SimRig(medium="water", target="scene", image_scale=args.scale).truth()
        with store.transaction() as session:
            version = versions.save_version(
                session, "default", "stereo", "water", water_doc_from_truth(truth),
                created_by="bench", verge_steps=0,
            )  # fmt: skip
            versions.activate(session, version, by="bench", approve=True)
        store.close()
        port = free_port()
        env = {
            **os.environ,
            "VERGECAL_DATA_DIR": str(data),
            "VERGECAL_ADMIN_PASSWORD": PASSWORD,
            "VERGECAL_CAMERAS": f"sim://?target=scene&medium=water&scale={args.scale}"
            f"&fps={args.fps}",
        }
        server = subprocess.Popen(
            [str(Path(sys.executable).parent / "vergecal"), "serve", "--port", str(port)],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        base = f"http://127.0.0.1:{port}"
        try:
            with httpx.Client(base_url=base, timeout=60) as client:
                deadline = time.monotonic() + START_TIMEOUT_S
                while True:
                    try:
                        if client.get("/api/health").status_code == 200:
                            break
                    except httpx.TransportError:
                        pass
                    if time.monotonic() > deadline or server.poll() is not None:
                        print("the service did not start", file=sys.stderr)
                        return 1
                    time.sleep(0.2)
                login = client.post(
                    "/api/auth/login", json={"username": "admin", "password": PASSWORD}
                )
                token = login.json()["access_token"]
                headers = {"Authorization": f"Bearer {token}"}
                while last_index(client, headers) < 3:  # warm: maps, cloud worker
                    time.sleep(0.2)
                report(args, base, token, client, headers, server.pid)
        finally:
            server.terminate()
            server.wait(30)
    return 0


def report(
    args: argparse.Namespace,
    base: str,
    token: str,
    client: httpx.Client,
    headers: dict[str, str],
    server: int,
) -> None:
    """Both measurements, printed."""
    size = f"{round(1292 * args.scale)}x{round(964 * args.scale)}"
    print(f"simulated tank in water, {size} at {args.fps:g} fps, {args.seconds:g} s per phase")
    first = run_viewers(base, token, client, headers, 1, args.seconds, server=server)
    (one,), rate_one = first.viewers, first.rate
    lat, pipe = one.latencies_ms, one.pipeline_ms
    print("\n1 viewer: capture-to-browser latency (ms)")
    print(
        f"  median {statistics.median(lat):.0f}, p90 {percentile(lat, 0.9):.0f}, "
        f"max {max(lat):.0f} over {len(lat)} frames"
    )
    print(
        f"  of which pipeline processing median {statistics.median(pipe):.0f} "
        f"(latency / processing {statistics.median(lat) / statistics.median(pipe):.2f}x); "
        f"the rest: waiting for the pipeline, encoding, sending"
    )
    produced = rate_one * args.seconds
    print(
        f"  pipeline {rate_one:.2f} results/s; the viewer got {len(one.indices)} of the "
        f"~{produced:.0f} results ({len(one.indices) / produced:.2f}x), missed {one.missed}"
    )
    many = run_viewers(base, token, client, headers, args.viewers, args.seconds, server=server)
    viewers, rate_n = many.viewers, many.rate
    produced = rate_n * args.seconds
    fps = [len(v.indices) / args.seconds for v in viewers]
    shares = [len(v.indices) / produced for v in viewers]
    lat_n = [x for v in viewers for x in v.latencies_ms]
    again = run_viewers(base, token, client, headers, 1, args.seconds, server=server)
    rate_again = again.rate
    rate_ref = (rate_one + rate_again) / 2
    cpu_ref = (first.server_cpu_ms + again.server_cpu_ms) / 2
    print(f"\n{args.viewers} viewers at once")
    print(
        f"  pipeline {rate_n:.2f} results/s ({rate_n / rate_ref:.2f}x its rate with 1 viewer: "
        f"{rate_one:.2f} before, {rate_again:.2f} after; the machine is shared)"
    )
    print(
        f"  service CPU per result {many.server_cpu_ms:.0f} ms against {cpu_ref:.0f} ms with 1 "
        f"viewer ({many.server_cpu_ms / cpu_ref:.2f}x; {first.server_cpu_ms:.0f} before, "
        f"{again.server_cpu_ms:.0f} after); the viewers' own CPU here "
        f"{many.viewers_cpu:.2f} cores"
    )
    print(
        f"  frames/s per viewer: min {min(fps):.2f}, median {statistics.median(fps):.2f}, "
        f"max {max(fps):.2f}; share of the pipeline's results received: median "
        f"{statistics.median(shares):.2f}x, min {min(shares):.2f}x"
    )
    print(
        f"  latency median {statistics.median(lat_n):.0f} ms, p90 {percentile(lat_n, 0.9):.0f} "
        f"({statistics.median(lat_n) / statistics.median(lat):.2f}x one viewer's); "
        f"missed per viewer max {max(v.missed for v in viewers)}; "
        f"{sum(v.bytes for v in viewers) / args.seconds / 1e6:.1f} MB/s sent in all"
    )


if __name__ == "__main__":
    sys.exit(main())
