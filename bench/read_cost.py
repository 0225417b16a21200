"""Benchmark: server CPU per read request, the service against a bare FastAPI app, no sockets.

The HTTP benchmark (``bench/read_latency.py``) gives what a client sees, but on a shared
machine its figures follow the neighbours' load. This one counts what one request costs the
server: both apps run in this process (the service with its lifespan: store, simulated rig,
monitor, authenticator; pipeline and viewer off), and each read endpoint is called
``--requests`` times through the ASGI interface (as uvicorn would, without HTTP parsing or
sockets), logged in as the first admin, in blocks alternating between the two apps (each figure
the smallest of its blocks). Printed per endpoint: wall time per request,
CPU time of the event-loop thread per request, and CPU time of the whole process per request
(worker threads included; the rig's own threads too, so run with ``--cameras`` set to a URL that
opens nothing, e.g. ``file:///nonexistent``, to leave the simulated cameras out), and the
service / bare ratios.

    .venv/bin/python bench/read_cost.py [--requests 400] [--cameras URL]
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from read_latency import ADMIN_PASSWORD, ENDPOINTS, RIG, baseline_app, store_calibration

WARM_UP = 50
"""Untimed requests per endpoint before the timed ones."""
BLOCKS = 5
"""Timed blocks per endpoint and app, alternating between the apps."""


async def call(app: Any, path: str, headers: list[tuple[bytes, bytes]]) -> int:
    """One ``GET path`` through ``app``'s ASGI interface; the status code."""
    scope = {
        "type": "http",
        "asgi": {"version": "3.0"},
        "http_version": "1.1",
        "method": "GET",
        "scheme": "http",
        "path": path,
        "raw_path": path.encode(),
        "query_string": b"",
        "root_path": "",
        "headers": [(b"host", b"127.0.0.1"), *headers],
        "client": ("127.0.0.1", 50000),
        "server": ("127.0.0.1", 8000),
    }
    status = 0

    async def receive() -> dict[str, Any]:
        return {"type": "http.request", "body": b"", "more_body": False}

    async def send(message: dict[str, Any]) -> None:
        nonlocal status
        if message["type"] == "http.response.start":
            status = message["status"]

    await app(scope, receive, send)
    return status


Figures = tuple[int, float, float, float]
"""(status, wall, loop-thread CPU, process CPU), seconds per request."""


async def block(app: Any, path: str, headers: list[tuple[bytes, bytes]], n: int) -> Figures:
    """The figures of ``n`` calls in a row."""
    wall, thread, process = time.perf_counter(), time.thread_time(), time.process_time()
    status = 0
    for _ in range(n):
        status = await call(app, path, headers)
    return (
        status,
        (time.perf_counter() - wall) / n,
        (time.thread_time() - thread) / n,
        (time.process_time() - process) / n,
    )


async def costs(
    apps: list[tuple[Any, list[tuple[bytes, bytes]]]], path: str, n: int, *, blocks: int
) -> list[Figures]:
    """The figures of each app on ``path``: ``blocks`` blocks of ``n / blocks`` calls, the apps
    alternating, each figure the smallest of its blocks (outside load only ever adds)."""
    for app, headers in apps:
        for _ in range(WARM_UP):
            await call(app, path, headers)
    seen: list[list[Figures]] = [[] for _ in apps]
    for _ in range(blocks):
        for k, (app, headers) in enumerate(apps):
            seen[k].append(await block(app, path, headers, max(n // blocks, 1)))
    return [
        (f[0][0], *(min(x[i] for x in f) for i in (1, 2, 3)))  # type: ignore[misc]
        for f in seen
    ]


async def measure(args: argparse.Namespace, data_dir: Path) -> None:
    from backend.config import load_settings
    from backend.main import create_app

    store_calibration(data_dir, 0.5)
    settings = load_settings(
        None,
        data_dir=data_dir,
        rig=RIG,
        medium="water",
        live=False,
        viewer=False,
        admin_password=ADMIN_PASSWORD,
        cameras=args.cameras,
    )
    service = create_app(settings)
    bare = baseline_app()
    async with service.router.lifespan_context(service):
        login = service.state.auth.login(
            service.state.store, "admin", ADMIN_PASSWORD, client="127.0.0.1"
        )
        token = [(b"authorization", f"Bearer {login.token}".encode())]
        await asyncio.sleep(2.0)  # the rig's threads started
        print(
            f"{args.requests} requests per endpoint, in a row (ms per request; cameras "
            f"{args.cameras})"
        )
        print(f"  {'':<24} {'':>6} {'wall':>7} {'loop CPU':>9} {'process CPU':>12}  ratio CPU")
        for path in ENDPOINTS:
            b, s = await costs([(bare, []), (service, token)], path, args.requests, blocks=BLOCKS)
            for label, f in (("bare", b), ("service", s)):
                print(
                    f"  {label + ' ' + path:<32} {f[0]:>3} {f[1] * 1e3:7.3f} {f[2] * 1e3:9.3f} "
                    f"{f[3] * 1e3:12.3f}" + (f"  x{s[3] / b[3]:.2f}" if label == "service" else "")
                )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--requests", type=int, default=400, help="timed requests per endpoint")
    parser.add_argument(
        "--cameras",
        default="sim://?target=scene&medium=water&scale=0.5&fps=10",
        help="camera URL of the service (default: the simulated scene, as read_latency.py)",
    )
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        asyncio.run(measure(args, Path(tmp) / "var"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
