"""Benchmark: read-endpoint latency with 50 concurrent clients while the live pipeline runs.

The service (``vergecal serve`` in its own process) runs the simulated rig in water with the
rig's true refractive calibration stored as the active version, so the live pipeline rectifies,
matches and builds clouds all along. 50 clients (``httpx.AsyncClient``, one keep-alive
connection each, logged in as the first admin) call the read endpoints in turn
(``/api/health``, ``/api/rig/state``, ``/api/telemetry/latest``, ``/api/live/status``,
``/api/alarms``) for ``--seconds``. The baseline, measured in the same run by the same clients:
a bare FastAPI app on uvicorn (another process, another port) answering a constant JSON object.
Printed: median, p95 and p99 latency and requests per second of both, per endpoint, the ratios
service / baseline, and the pipeline's frame rate before and under the load.

The clients run in this process (one event loop), so their own cost is in both figures alike.

    .venv/bin/python bench/read_latency.py [--clients 50] [--seconds 20] [--scale 0.5]
"""

from __future__ import annotations

import argparse
import asyncio
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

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
BASELINE_PATH = "/const"
ADMIN_PASSWORD = "bench-admin-password"
RIG = "bench"
START_TIMEOUT_S = 90.0


@dataclass(frozen=True)
class Load:
    """Latencies (seconds) of the requests of one run, with their path, and the run's span."""

    paths: list[str]
    latency_s: np.ndarray
    failures: int
    span_s: float


def baseline_app():  # type: ignore[no-untyped-def]
    """The bare FastAPI app: ``GET /const`` answers a constant JSON object."""
    from fastapi import FastAPI

    app = FastAPI()

    @app.get(BASELINE_PATH)
    def const() -> dict[str, object]:
        return {"status": "ok", "parts": [{"name": "cameras", "ok": True}]}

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


def stop(process: subprocess.Popen[bytes]) -> None:
    """Ctrl-C the server and wait for it (killed after 30 s)."""
    process.send_signal(signal.SIGINT)
    try:
        process.wait(timeout=30)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


async def run_load(
    base: str, paths: tuple[str, ...], *, clients: int, seconds: float, headers: dict[str, str]
) -> Load:
    """``clients`` keep-alive clients calling ``paths`` in turn for ``seconds``."""
    limits = httpx.Limits(max_connections=1, max_keepalive_connections=1)
    sessions = [
        httpx.AsyncClient(base_url=base, headers=headers, limits=limits, timeout=30)
        for _ in range(clients)
    ]
    done: list[str] = []
    latency: list[float] = []
    failures = 0

    async def one(client: httpx.AsyncClient, first: int, until: float) -> None:
        nonlocal failures
        k = first
        while time.perf_counter() < until:
            path = paths[k % len(paths)]
            start = time.perf_counter()
            answer = await client.get(path)
            latency.append(time.perf_counter() - start)
            done.append(path)
            failures += answer.status_code != 200
            k += 1

    try:
        # every connection opened (and the app warm) before the clock starts
        await asyncio.gather(*(s.get(paths[i % len(paths)]) for i, s in enumerate(sessions)))
        start = time.perf_counter()
        until = start + seconds
        await asyncio.gather(*(one(s, i, until) for i, s in enumerate(sessions)))
        span = time.perf_counter() - start
    finally:
        await asyncio.gather(*(s.aclose() for s in sessions))
    return Load(done, np.asarray(latency), failures, span)


def figures(latency_s: np.ndarray, span_s: float) -> tuple[float, float, float, float]:
    """(median, p95, p99 in milliseconds, requests per second)."""
    p50, p95, p99 = np.percentile(latency_s, [50, 95, 99]) * 1e3
    return float(p50), float(p95), float(p99), latency_s.size / span_s


def show(label: str, latency_s: np.ndarray, span_s: float) -> None:
    p50, p95, p99, rate = figures(latency_s, span_s)
    print(
        f"  {label:<26} {latency_s.size:>7} req  {rate:>7.0f} req/s  "
        f"median {p50:6.1f} ms  p95 {p95:6.1f} ms  p99 {p99:6.1f} ms"
    )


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


def live_fps(base: str, headers: dict[str, str]) -> str:
    """The pipeline's state, frame rate and dropped count, as one line."""
    s = httpx.get(base + "/api/live/status", headers=headers, timeout=10).json()
    return f"{s['state']}, {s['fps']:.1f} fps, {s['processed']} processed, {s['dropped']} dropped"


def wait_for_pipeline(base: str, headers: dict[str, str]) -> None:
    """Wait until the live pipeline has processed a few pairs (maps built, matcher warm)."""
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        status = httpx.get(base + "/api/live/status", headers=headers, timeout=10).json()
        if status["processed"] >= 3:
            return
        time.sleep(0.5)
    raise RuntimeError(f"the live pipeline processed no pairs in {START_TIMEOUT_S:g} s")


def measure_service(args: argparse.Namespace, *, live: bool) -> tuple[Load, str, str]:
    """The load on ``vergecal serve`` (its own process, a fresh store); with ``live``, the
    pipeline's status line before and after the load too."""
    with tempfile.TemporaryDirectory() as tmp:
        data_dir = Path(tmp) / "var"
        store_calibration(data_dir, args.scale)
        port = free_port()
        env = {
            **os.environ,
            "VERGECAL_DATA_DIR": str(data_dir),
            "VERGECAL_PORT": str(port),
            "VERGECAL_RIG": RIG,
            "VERGECAL_MEDIUM": "water",
            "VERGECAL_LIVE": "true" if live else "false",
            "VERGECAL_ADMIN_PASSWORD": ADMIN_PASSWORD,
            "VERGECAL_CAMERAS": (
                f"sim://?target=scene&medium=water&scale={args.scale:g}&fps={args.fps:g}"
            ),
        }
        with open(Path(tmp) / "serve.log", "wb") as log:
            service = subprocess.Popen(
                [str(Path(sys.executable).parent / "vergecal"), "serve", "--port", str(port)],
                env=env,
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
            )
            try:
                base = f"http://127.0.0.1:{port}"
                wait_until_up(base + "/api/health", service)
                login = httpx.post(
                    base + "/api/auth/login",
                    json={"username": "admin", "password": ADMIN_PASSWORD},
                    timeout=30,
                )
                login.raise_for_status()
                headers = {"Authorization": f"Bearer {login.json()['access_token']}"}
                before = under = "off"
                if live:
                    wait_for_pipeline(base, headers)
                    before = live_fps(base, headers)
                load = asyncio.run(
                    run_load(
                        base, ENDPOINTS, clients=args.clients, seconds=args.seconds, headers=headers
                    )
                )
                if live:
                    under = live_fps(base, headers)
            finally:
                stop(service)
    return load, before, under


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=50)
    parser.add_argument("--seconds", type=float, default=20.0, help="length of each load run")
    parser.add_argument("--scale", type=float, default=0.5, help="simulated image scale")
    parser.add_argument("--fps", type=float, default=10.0, help="simulated camera frame rate")
    parser.add_argument("--baseline-server", type=int, metavar="PORT", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.baseline_server:
        serve_baseline(args.baseline_server)
        return 0

    port = free_port()
    baseline = subprocess.Popen(
        [sys.executable, __file__, "--baseline-server", str(port)], stdin=subprocess.DEVNULL
    )
    try:
        base = f"http://127.0.0.1:{port}"
        wait_until_up(base + BASELINE_PATH, baseline)
        bare = asyncio.run(
            run_load(base, (BASELINE_PATH,), clients=args.clients, seconds=args.seconds, headers={})
        )
    finally:
        stop(baseline)

    idle, _, _ = measure_service(args, live=False)
    app, before, under = measure_service(args, live=True)

    print(
        f"{args.clients} clients, {args.seconds:g} s each, {os.cpu_count()} CPUs; "
        f"simulated rig at scale {args.scale:g}, {args.fps:g} fps"
    )
    print(f"  live pipeline before the load: {before}")
    print(f"  live pipeline after the load:  {under}")
    show("baseline (constant JSON)", bare.latency_s, bare.span_s)
    show("vergecal, pipeline off", idle.latency_s, idle.span_s)
    show("vergecal, pipeline on", app.latency_s, app.span_s)
    paths = np.asarray(app.paths)
    for path in ENDPOINTS:
        show(path, app.latency_s[paths == path], app.span_s)
    print(
        f"  non-200 answers: baseline {bare.failures}, pipeline on {app.failures}, pipeline off "
        f"{idle.failures} (/api/live/status answers 503 without a pipeline)"
    )
    for label, load in (("pipeline off", idle), ("pipeline on", app)):
        ratios = [
            a / b
            for a, b in zip(
                figures(load.latency_s, load.span_s),
                figures(bare.latency_s, bare.span_s),
                strict=True,
            )
        ]
        print(
            f"  ratio vergecal ({label}) / baseline: median x{ratios[0]:.2f}, "
            f"p95 x{ratios[1]:.2f}, p99 x{ratios[2]:.2f}, req/s x{ratios[3]:.2f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
