"""Benchmark: read-endpoint latency with 50 concurrent clients while the live pipeline runs.

Three servers, each its own process, measured in one run by the same clients:

- (a) a bare FastAPI app on uvicorn answering the same five paths with ``def`` routes that
  return a constant JSON object (no rig, no authentication, no store);
- (b) the service (``vergecal serve``, a fresh store) with the live pipeline off
  (``VERGECAL_LIVE=false``): the simulated rig's cameras and controller still run;
- (c) the service with the live pipeline on: the simulated rig in water with the rig's true
  refractive calibration active, so it rectifies, matches, builds clouds and feeds the viewer.

50 clients (``httpx.AsyncClient``, one keep-alive connection each, logged in as the first admin)
call the read endpoints in turn (``/api/health``, ``/api/rig/state``, ``/api/telemetry/latest``,
``/api/live/status``, ``/api/alarms``). The machine is shared (other test runs come and go), so
the servers are measured in interleaved rounds (``--rounds``, each ``--seconds / --rounds``
long, the order rotated): while one is measured, the others are frozen with SIGSTOP (their whole
process group), so the pipeline of (c) does not load the figures of (a) and (b), and a burst of
outside load hits all of them alike. Printed: requests per second and p50/p95/p99 latency of
each, per endpoint for (c), the ratios to (a), and the pipeline's frame rate alone and under the
read load.

``--compare DIR`` also measures (b) and (c) of another checkout of the repository (a complete
tree, e.g. ``git archive`` of an older commit), in the same rounds: before/after figures of a
change, from one run.

The clients run in this process (one event loop), so their own cost is in every figure alike.

    .venv/bin/python bench/read_latency.py [--clients 50] [--seconds 20] [--rounds 5]
        [--scale 0.5] [--fps 10] [--compare DIR]
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import numpy as np
from live_pipeline import water_doc_from_truth

from calib_store import versions
from calib_store.db import open_store
from hw.sim import SimRig

ENDPOINTS = (
    "/api/health",
    "/api/rig/state",
    "/api/telemetry/latest",
    "/api/live/status",
    "/api/alarms",
)
CONSTANT: dict[str, object] = {
    "status": "ok",
    "parts": {"cameras": {"ok": True, "detail": "sim://"}},
}
"""What the bare app answers on every path."""
ADMIN_PASSWORD = "bench-admin-password"
RIG = "bench"
START_TIMEOUT_S = 120.0
SETTLE_S = 0.5
"""Pause after a server is thawed before its round starts, seconds."""
QUIET_S = 10.0
"""How long the pipeline's frame rate is measured with no read load, seconds."""
REPO = Path(__file__).resolve().parent.parent


@dataclass
class Server:
    """One server under test and the figures gathered from it.

    Attributes:
        label: what it is, for the table.
        base: its URL.
        process: its process (the leader of its own process group).
        live: it runs the live pipeline.
        headers: the clients' headers (a bearer token for the service).
        latency_s: latencies of the timed requests, seconds.
        paths: the path of each timed request.
        failures: non-200 answers.
        span_s: total length of its timed rounds, seconds.
        processed: pairs the pipeline processed during the timed rounds.
        processed_s: the time those pairs were counted over, seconds.
    """

    label: str
    base: str
    process: subprocess.Popen[bytes]
    live: bool = False
    headers: dict[str, str] = field(default_factory=dict)
    latency_s: list[float] = field(default_factory=list)
    paths: list[str] = field(default_factory=list)
    failures: int = 0
    span_s: float = 0.0
    processed: int = 0
    processed_s: float = 0.0

    def signal(self, number: int) -> None:
        """Send ``number`` to the server's whole process group (its workers too)."""
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.process.pid, number)


def baseline_app() -> Any:
    """The bare FastAPI app: each of ``ENDPOINTS`` answers ``CONSTANT`` from a ``def`` route."""
    from fastapi import FastAPI

    app = FastAPI()

    def const() -> dict[str, object]:
        return CONSTANT

    for path in ENDPOINTS:
        app.add_api_route(path, const, methods=["GET"])
    return app


def serve_baseline(port: int) -> None:
    """Run the baseline app on ``port`` until killed (the child process's body)."""
    import uvicorn

    uvicorn.run(baseline_app(), host="127.0.0.1", port=port, log_level="warning")


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_until_up(url: str, process: subprocess.Popen[bytes]) -> None:
    """Poll ``url`` until it answers 200; raise when ``process`` ends or time runs out."""
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError(f"the server ended with {process.returncode}")
        try:
            if httpx.get(url, timeout=2).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    raise RuntimeError(f"{url} did not answer within {START_TIMEOUT_S:g} s")


def stop(server: Server) -> None:
    """Thaw the server, Ctrl-C it and wait for it (killed after 30 s)."""
    server.signal(signal.SIGCONT)
    server.signal(signal.SIGINT)
    try:
        server.process.wait(timeout=30)
    except subprocess.TimeoutExpired:
        server.signal(signal.SIGKILL)
        server.process.wait()


def store_calibration(data_dir: Path, scale: float) -> None:
    """The simulated rig's true water calibration, active for ``RIG`` in a new store."""
    doc = water_doc_from_truth(SimRig(medium="water", target="scene", image_scale=scale).truth())
    store = open_store(data_dir)
    try:
        with store.transaction() as session:
            v = versions.save_version(
                session, RIG, "stereo", "water", doc, created_by="bench", verge_steps=0
            )
            versions.activate(session, v, by="bench", approve=True)
    finally:
        store.close()


def start_baseline() -> Server:
    """Start (a), the bare app, in its own process group."""
    port = free_port()
    process = subprocess.Popen(
        [sys.executable, __file__, "--baseline-server", str(port)],
        stdin=subprocess.DEVNULL,
        start_new_session=True,
    )
    return Server("(a) bare FastAPI", f"http://127.0.0.1:{port}", process)


def start_service(
    label: str,
    tmp: Path,
    args: argparse.Namespace,
    *,
    live: bool,
    checkout: Path,
    env: dict[str, str] | None = None,
) -> Server:
    """Start ``vergecal serve`` of ``checkout`` on a fresh store under ``tmp`` (``env``: more
    or other environment variables)."""
    data_dir = tmp / "var"
    store_calibration(data_dir, args.scale)
    port = free_port()
    environment = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join(
            [str(checkout), *os.environ.get("PYTHONPATH", "").split(os.pathsep)]
        ).rstrip(os.pathsep),
        "VERGECAL_DATA_DIR": str(data_dir),
        "VERGECAL_PORT": str(port),
        "VERGECAL_RIG": RIG,
        "VERGECAL_MEDIUM": "water",
        "VERGECAL_LIVE": "true" if live else "false",
        "VERGECAL_ADMIN_PASSWORD": ADMIN_PASSWORD,
        "VERGECAL_VIEWER_PORT": "0",  # any free port: several services at once
        "VERGECAL_CAMERAS": f"sim://?target=scene&medium=water&scale={args.scale:g}&fps={args.fps:g}",
        **(env or {}),
    }
    with open(tmp / "serve.log", "wb") as log:
        process = subprocess.Popen(
            [sys.executable, "-m", "backend.cli.main", "serve", "--port", str(port)],
            cwd=checkout,
            env=environment,
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    return Server(label, f"http://127.0.0.1:{port}", process, live=live)


def log_in(server: Server) -> None:
    """Log in as the first admin; the token goes into the server's client headers."""
    login = httpx.post(
        server.base + "/api/auth/login",
        json={"username": "admin", "password": ADMIN_PASSWORD},
        timeout=60,
    )
    login.raise_for_status()
    server.headers = {"Authorization": f"Bearer {login.json()['access_token']}"}


def processed(server: Server) -> int:
    """Pairs the server's live pipeline has processed so far."""
    status = httpx.get(server.base + "/api/live/status", headers=server.headers, timeout=60)
    status.raise_for_status()
    return int(status.json()["processed"])


def wait_for_pipeline(server: Server) -> None:
    """Wait until the live pipeline has processed a few pairs (maps built, matcher warm)."""
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if processed(server) >= 3:
            return
        time.sleep(0.5)
    raise RuntimeError(f"the live pipeline processed no pairs in {START_TIMEOUT_S:g} s")


@contextlib.contextmanager
def thawed(server: Server) -> Iterator[None]:
    """The server running (SIGCONT) for the block, frozen (SIGSTOP) again after it."""
    server.signal(signal.SIGCONT)
    time.sleep(SETTLE_S)
    try:
        yield
    finally:
        server.signal(signal.SIGSTOP)


def quiet_fps(server: Server) -> float:
    """The pipeline's pairs per second with no read load (the other servers frozen)."""
    with thawed(server):
        first, start = processed(server), time.perf_counter()
        time.sleep(QUIET_S)
        return (processed(server) - first) / (time.perf_counter() - start)


async def one_round(server: Server, sessions: list[httpx.AsyncClient], seconds: float) -> None:
    """``sessions`` calling the server's paths in turn for ``seconds``; figures into ``server``."""
    paths = ENDPOINTS

    async def one(client: httpx.AsyncClient, first: int, until: float) -> None:
        k = first
        while time.perf_counter() < until:
            path = paths[k % len(paths)]
            start = time.perf_counter()
            answer = await client.get(path)
            server.latency_s.append(time.perf_counter() - start)
            server.paths.append(path)
            server.failures += answer.status_code != 200
            k += 1

    # every connection open (again) and the server awake before the clock starts
    await asyncio.gather(*(s.get(paths[i % len(paths)]) for i, s in enumerate(sessions)))
    start = time.perf_counter()
    await asyncio.gather(*(one(s, i, start + seconds) for i, s in enumerate(sessions)))
    server.span_s += time.perf_counter() - start


async def measure(servers: list[Server], args: argparse.Namespace) -> None:
    """The interleaved rounds: each server thawed in turn, loaded, frozen again."""
    limits = httpx.Limits(max_connections=1, max_keepalive_connections=1)
    sessions = {
        s.label: [
            httpx.AsyncClient(base_url=s.base, headers=s.headers, limits=limits, timeout=60)
            for _ in range(args.clients)
        ]
        for s in servers
    }
    try:
        for r in range(args.rounds):
            for k in range(len(servers)):
                server = servers[(r + k) % len(servers)]
                with thawed(server):
                    start, before = time.perf_counter(), processed(server) if server.live else 0
                    await one_round(server, sessions[server.label], args.seconds / args.rounds)
                    if server.live:
                        server.processed += processed(server) - before
                        server.processed_s += time.perf_counter() - start
    finally:
        for clients in sessions.values():
            await asyncio.gather(*(c.aclose() for c in clients))


def figures(server: Server, path: str | None = None) -> tuple[int, float, float, float, float]:
    """(requests, requests per second, p50, p95, p99 in milliseconds) of ``server`` (of one
    ``path``: its requests per second over the whole span)."""
    latency = np.asarray(server.latency_s)
    if path is not None:
        latency = latency[np.asarray(server.paths) == path]
    p50, p95, p99 = np.percentile(latency, [50, 95, 99]) * 1e3
    return latency.size, latency.size / server.span_s, float(p50), float(p95), float(p99)


def row(label: str, f: tuple[int, float, float, float, float]) -> str:
    n, rate, p50, p95, p99 = f
    return f"  {label:<34} {n:>8} {rate:>8.0f} {p50:>8.1f} {p95:>8.1f} {p99:>8.1f}"


def report(servers: list[Server], quiet: dict[str, float], args: argparse.Namespace) -> None:
    """Print the table, the per-endpoint rows of the live services, the ratios and the fps."""
    load = os.getloadavg()[0]
    print(
        f"{args.clients} clients; {args.rounds} interleaved rounds of "
        f"{args.seconds / args.rounds:g} s per server (the others frozen); {os.cpu_count()} CPUs, "
        f"load average {load:.1f} at the end; simulated rig at scale {args.scale:g}, "
        f"{args.fps:g} fps"
    )
    print(f"  {'':<34} {'requests':>8} {'req/s':>8} {'p50 ms':>8} {'p95 ms':>8} {'p99 ms':>8}")
    for s in servers:
        print(row(s.label, figures(s)))
        if s.live:
            for path in ENDPOINTS:
                print(row("    " + path, figures(s, path)))
    bare = figures(servers[0])
    print("  ratios to (a):")
    for s in servers[1:]:
        f = figures(s)
        print(
            f"    {s.label:<32} req/s x{f[1] / bare[1]:.2f}, p50 x{f[2] / bare[2]:.2f}, "
            f"p95 x{f[3] / bare[3]:.2f}, p99 x{f[4] / bare[4]:.2f}"
        )
    for s in servers:
        if s.live:
            print(
                f"  live pipeline of {s.label}: {quiet[s.label]:.2f} pairs/s alone, "
                f"{s.processed / s.processed_s:.2f} pairs/s under the read load"
            )
    failures = ", ".join(f"{s.label} {s.failures}" for s in servers)
    print(f"  non-200 answers: {failures} (/api/live/status is 503 without the pipeline)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=50)
    parser.add_argument("--seconds", type=float, default=20.0, help="timed seconds per server")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved rounds")
    parser.add_argument("--scale", type=float, default=0.5, help="simulated image scale")
    parser.add_argument("--fps", type=float, default=10.0, help="simulated camera frame rate")
    parser.add_argument(
        "--compare", type=Path, metavar="DIR", help="also measure the service of this checkout"
    )
    parser.add_argument("--baseline-server", type=int, metavar="PORT", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.baseline_server:
        serve_baseline(args.baseline_server)
        return 0
    if args.compare is not None and not (args.compare / "backend" / "main.py").is_file():
        parser.error(f"{args.compare} is not a checkout of this repository")

    checkouts = [("", REPO)]
    if args.compare is not None:
        checkouts.append((f" [{args.compare.name}]", args.compare.resolve()))
    with tempfile.TemporaryDirectory() as tmp:
        servers = [start_baseline()]
        try:
            for suffix, checkout in checkouts:
                for live, label in ((False, "(b) pipeline off"), (True, "(c) pipeline on")):
                    folder = Path(tmp) / f"{len(servers)}"
                    folder.mkdir()
                    servers.append(
                        start_service(label + suffix, folder, args, live=live, checkout=checkout)
                    )
            for s in servers:
                wait_until_up(s.base + ENDPOINTS[0], s.process)
                if s is not servers[0]:
                    log_in(s)
            for s in servers:
                if s.live:
                    wait_for_pipeline(s)
                s.signal(signal.SIGSTOP)
            quiet = {s.label: quiet_fps(s) for s in servers if s.live}
            asyncio.run(measure(servers, args))
        finally:
            for s in servers:
                stop(s)
    report(servers, quiet, args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
