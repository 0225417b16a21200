"""Benchmark: does the 3D viewer slow the live pipeline? Results per second with it off and on.

One process, as in the service: the live pipeline (``LivePipeline``, fed a new pair of the
simulated tank scene in water whenever it asks, so it runs flat out; the true refractive
calibration active in a temporary store; the cloud on, its open3d part in the worker process)
and, in the "on" phases, the viser server with ``RigScene`` subscribed to the pipeline and
``--clients`` WebSocket clients speaking viser's protocol, reading everything it sends (the
cloud, the frusta textures, the texts: what a browser receives), in a child process of their own
(``--read PORT``) so that their CPU is not counted. Phases alternate off, on, off, on, ... so a
load that comes and goes on the machine weighs on both; each phase counts the results the
pipeline published in ``--seconds`` and this process's CPU time (all threads: the pipeline's,
the subscription's, viser's event loop; not the cloud worker's child process) and, exactly, the
CPU time of the viewer's own two threads (the subscription's, which draws, and viser's event
loop, which serialises and sends), per result: what the viewer takes from the machine.

    .venv/bin/python bench/viewer.py [--scale 0.5] [--seconds 15] [--rounds 3] [--clients 2]
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import viser
from live_pipeline import water_doc_from_truth  # bench/ is on sys.path when run as a script
from websockets.sync.client import ClientConnection, connect

from backend.live import LivePipeline, LiveSettings, store_loader
from backend.live.cloud import shutdown_worker
from backend.live.settings import MatcherSettings
from backend.viz.scene import RigScene
from calib_store import versions
from calib_store.db import open_store
from hw.cameras import FramePair
from hw.sim import SimRig


@dataclass(frozen=True)
class Phase:
    """One timed phase."""

    viewer: bool
    results: int
    seconds: float
    cpu_s: float
    received_bytes: int
    received_messages: int
    viewer_cpu_s: float = 0.0

    @property
    def rate(self) -> float:
        return self.results / self.seconds

    @property
    def cpu_ms_per_result(self) -> float:
        return 1000.0 * self.cpu_s / max(self.results, 1)

    @property
    def viewer_ms_per_result(self) -> float:
        return 1000.0 * self.viewer_cpu_s / max(self.results, 1)


def thread_cpu_s(threads: list[threading.Thread]) -> float:
    """CPU time of ``threads`` so far, seconds (Linux: their CPU clocks)."""
    total = 0.0
    for thread in threads:
        assert thread.ident is not None
        total += time.clock_gettime(time.pthread_getcpuclockid(thread.ident))
    return total


class ViserClient:
    """A WebSocket client of the viser server that reads (and counts) everything it is sent."""

    def __init__(self, port: int) -> None:
        self.bytes = self.messages = 0
        self._ws: ClientConnection = connect(
            f"ws://127.0.0.1:{port}",
            subprotocols=[f"viser-v{viser.__version__}"],  # type: ignore[list-item]
            max_size=None,
        )
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        try:
            for message in self._ws:
                self.bytes += len(message)
                self.messages += 1
        except Exception:  # closed at the end of the phase
            return

    def close(self) -> None:
        self._ws.close()
        self._thread.join(5)


def read_viewer(port: int, clients: int) -> None:
    """The child process: ``clients`` readers until stdin closes; then their totals as JSON."""
    readers = [ViserClient(port) for _ in range(clients)]
    print("ready", flush=True)
    sys.stdin.read()
    for reader in readers:
        reader.close()
    print(json.dumps([sum(r.bytes for r in readers), sum(r.messages for r in readers)]))


def run_phase(pipeline: LivePipeline, *, viewer: bool, seconds: float, clients: int) -> Phase:
    server = sub = child = None
    threads: list[threading.Thread] = []
    if viewer:
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
        scene = RigScene(server, deg_per_step=5.625)
        sub = pipeline.subscribe(scene.show)
        child = subprocess.Popen(
            [sys.executable, __file__, "--read", str(server.get_port()), "--clients", str(clients)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        assert child.stdout is not None and child.stdout.readline().strip() == "ready"
        pipeline.wait_result(after=_index(pipeline), timeout=120)  # the scene gets going
        loop_thread = server._websock_server._server_thread  # viser's event loop
        assert loop_thread is not None
        threads = [sub._thread, loop_thread]
    start_index, start, cpu = _index(pipeline), time.perf_counter(), time.process_time()
    viewer_cpu = thread_cpu_s(threads)
    time.sleep(seconds)
    results = _index(pipeline) - start_index
    elapsed, cpu_s = time.perf_counter() - start, time.process_time() - cpu
    viewer_cpu = thread_cpu_s(threads) - viewer_cpu
    received = [0, 0]
    if child is not None:
        out, _ = child.communicate(timeout=60)
        received = json.loads(out.strip().splitlines()[-1])
    if sub is not None:
        sub.close()
    if server is not None:
        server.stop()
    return Phase(viewer, results, elapsed, cpu_s, *received, viewer_cpu_s=viewer_cpu)


def _index(pipeline: LivePipeline) -> int:
    latest = pipeline.latest()
    return 0 if latest is None else latest.index


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scale", type=float, default=0.5, help="image scale (0.5: 646x482)")
    parser.add_argument("--seconds", type=float, default=15.0, help="length of a phase")
    parser.add_argument("--rounds", type=int, default=3, help="off/on rounds")
    parser.add_argument("--clients", type=int, default=2, help="viser WebSocket clients")
    parser.add_argument("--pairs", type=int, default=4, help="distinct frames rendered")
    parser.add_argument("--read", type=int, metavar="PORT", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.read is not None:
        read_viewer(args.read, args.clients)
        return

    rig = SimRig(medium="water", target="scene", image_scale=args.scale)
    frames = [rig.render() for _ in range(args.pairs)]
    truth = rig.truth()
    with tempfile.TemporaryDirectory() as tmp:
        store = open_store(Path(tmp))
        with store.transaction() as session:
            v = versions.save_version(
                session, "bench", "stereo", "water", water_doc_from_truth(truth),
                created_by="bench", verge_steps=0,
            )  # fmt: skip
            versions.activate(session, v, by="bench", approve=True)
        counter = itertools.count()

        def camera() -> FramePair:
            seq = next(counter)
            left, right = frames[seq % len(frames)]
            t = time.time()
            return FramePair(seq, t, t, left, right, (0, 0))

        settings = LiveSettings(matcher=MatcherSettings(range_m=(1.5, 6.0)))
        pipeline = LivePipeline(camera, store_loader(store, "bench", "water"), settings=settings)
        pipeline.start()
        try:
            first = pipeline.wait_result(after=0, timeout=600)  # maps built, open3d started
            assert first is not None and first.error is None, first and first.error
            w, h = truth["left"]["image_size"]
            print(
                f"{w}x{h}, cloud {first.stats()['cloud_points']} points, {args.clients} viser "
                f"clients, {args.rounds} rounds of {args.seconds:.0f} s off / on"
            )
            phases = []
            for _ in range(args.rounds):
                for viewer in (False, True):
                    phase = run_phase(
                        pipeline, viewer=viewer, seconds=args.seconds, clients=args.clients
                    )
                    phases.append(phase)
                    received = (
                        f" (viewer threads {phase.viewer_ms_per_result:.1f})"
                        f", clients got {phase.received_messages / phase.seconds:.1f} msg/s, "
                        f"{phase.received_bytes / phase.seconds / 1e6:.2f} MB/s in all"
                        if viewer
                        else ""
                    )
                    print(
                        f"  viewer {'on ' if viewer else 'off'}: {phase.rate:5.2f} results/s, "
                        f"{phase.cpu_ms_per_result:6.0f} ms CPU per result{received}"
                    )
        finally:
            pipeline.stop()
            shutdown_worker()
            store.close()
    off = [p for p in phases if not p.viewer]
    on = [p for p in phases if p.viewer]
    rate_ratio = statistics.mean(p.rate for p in on) / statistics.mean(p.rate for p in off)
    cpu_ratio = statistics.mean(p.cpu_ms_per_result for p in on) / statistics.mean(
        p.cpu_ms_per_result for p in off
    )
    viewer_ms = statistics.mean(p.viewer_ms_per_result for p in on)
    off_ms = statistics.mean(p.cpu_ms_per_result for p in off)
    spread = np.std([p.rate for p in off]) / statistics.mean(p.rate for p in off)
    print(
        f"results/s on / off: {rate_ratio:.2f}x (off phases vary by {100 * spread:.0f} %); "
        f"CPU per result on / off: {cpu_ratio:.2f}x; the viewer's threads: {viewer_ms:.1f} ms "
        f"CPU per result ({100 * viewer_ms / off_ms:.1f} % of the CPU per result with it off)"
    )


if __name__ == "__main__":
    main()
