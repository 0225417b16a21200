"""Run the real application on a real socket on 127.0.0.1, in this process (uvicorn in a thread).

    with running_app(settings) as base:          # base = "http://127.0.0.1:PORT"
        httpx.get(base + "/api/health")

The app's lifespan runs (the store is opened, the simulated rig and its firmware on a pty start),
so tests talk to it exactly as a browser would: HTTP and WebSocket over TCP.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import uvicorn
from fastapi import FastAPI

from backend.config import Settings, load_settings
from backend.main import create_app

START_TIMEOUT_S = 60.0


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def app_settings(tmp_path: Path, **overrides: Any) -> Settings:
    """Settings for a test: data under ``tmp_path / "var"``, free ports (the service's and the
    viewer's), small simulated frames."""
    defaults: dict[str, Any] = {
        "data_dir": tmp_path / "var",
        "port": free_port(),
        "viewer_port": free_port(),  # the 3D viewer (viser) of each test app on its own port
        "cameras": "sim://?target=scene&medium=water&scale=0.25&fps=5",
    }
    return load_settings(None, **{**defaults, **overrides})


@contextmanager
def running_app(settings: Settings, *, app: FastAPI | None = None) -> Iterator[str]:
    """Serve ``create_app(settings)`` on ``settings.host:settings.port`` until the block ends.

    Args:
        settings: the app's settings.
        app: ``create_app(settings)`` made by the caller (to reach ``app.state``), or None.

    Yields:
        The base URL, ``http://HOST:PORT``.

    Raises:
        RuntimeError: the server did not start within ``START_TIMEOUT_S``.
    """
    config = uvicorn.Config(
        app or create_app(settings), host=settings.host, port=settings.port, log_level="warning"
    )
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, name="uvicorn", daemon=True)
    thread.start()
    deadline = time.monotonic() + START_TIMEOUT_S
    while not server.started:
        if not thread.is_alive() or time.monotonic() > deadline:
            server.should_exit = True
            raise RuntimeError("the application did not start (see the log above)")
        time.sleep(0.05)
    try:
        yield f"http://{settings.host}:{settings.port}"
    finally:
        server.should_exit = True
        thread.join(timeout=30)
