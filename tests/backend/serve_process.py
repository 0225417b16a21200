"""Run ``vergecal serve`` as a user starts it: a real process on a free port on 127.0.0.1.

    with serving(tmp_path, VERGECAL_SERIAL="/dev/ttyUSB7") as base:   # base = "http://127.0.0.1:P"
        status, body = get(base + "/api/health")

The process's stdout and stderr go to ``tmp_path / "serve.log"``.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

VERGECAL = str(Path(sys.executable).with_name("vergecal"))

ADMIN_PASSWORD = "serve-test-admin"
"""The first admin's password of the served store (``VERGECAL_ADMIN_PASSWORD``)."""


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def get(url: str, token: str | None = None) -> tuple[int, bytes]:
    """``GET url`` -> (status, body); an HTTP error status is returned, not raised."""
    headers = {"Authorization": f"Bearer {token}"} if token else {}
    try:
        with urllib.request.urlopen(
            urllib.request.Request(url, headers=headers), timeout=5
        ) as response:
            return response.status, response.read()
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read()


@contextmanager
def serving(tmp_path: Path, *args: str, **env: str) -> Iterator[str]:
    """Run ``vergecal serve --port P *args`` until the block ends; yields the base URL.

    Args:
        tmp_path: holds the data directory (``var``) and ``serve.log``.
        *args: more command-line arguments (``"--config", "rig.env"``).
        **env: ``VERGECAL_*`` variables on top of the test's environment.
    """
    port = free_port()
    environment = {
        **os.environ,
        "VERGECAL_DATA_DIR": str(tmp_path / "var"),
        "VERGECAL_ADMIN_PASSWORD": ADMIN_PASSWORD,
        **env,
    }
    log = (tmp_path / "serve.log").open("w")
    proc = subprocess.Popen(
        [VERGECAL, "serve", "--port", str(port), *args], env=environment, stdout=log, stderr=log
    )
    base = f"http://127.0.0.1:{port}"
    try:
        for _ in range(600):
            try:
                if get(base + "/api/health")[0] == 200:
                    break
            except OSError:
                pass
            assert proc.poll() is None, (tmp_path / "serve.log").read_text()
            time.sleep(0.1)
        yield base
    finally:
        proc.terminate()
        proc.wait(timeout=20)
        log.close()


def run_serve(args: Sequence[str], **env: str) -> subprocess.CompletedProcess[str]:
    """``vergecal serve *args`` to its end (for the refusals), output captured."""
    return subprocess.run(
        [VERGECAL, "serve", *args],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, **env},
    )


def login(base: str) -> str:
    """A token of the first admin."""
    body = json.dumps({"username": "admin", "password": ADMIN_PASSWORD}).encode()
    request = urllib.request.Request(
        base + "/api/auth/login", data=body, headers={"Content-Type": "application/json"}
    )
    with urllib.request.urlopen(request, timeout=10) as response:
        return str(json.loads(response.read())["access_token"])


def wait_for(base: str, path: str, token: str | None = None) -> bytes:
    """The body of ``GET path`` once it answers 200 (up to 30 s)."""
    for _ in range(300):
        status, body = get(base + path, token)
        if status == 200:
            return body
        time.sleep(0.1)
    raise AssertionError(f"{path} never answered 200 (last {status}: {body[:200]!r})")


def health_until(base: str, done: Callable[[dict[str, Any]], bool], *, tries: int = 150) -> Any:
    """``/api/health`` polled every 0.1 s until ``done(health)``; the last answer either way."""
    for _ in range(tries):
        health = json.loads(wait_for(base, "/api/health"))
        if done(health):
            break
        time.sleep(0.1)
    return health


def log_until(tmp_path: Path, text: str, *, tries: int = 300) -> str:
    """``serve.log`` read every 0.1 s until it holds ``text``; the log then, or AssertionError.

    The service logs a part's change from its watcher thread (every 0.5 s), a moment after
    ``/api/health`` already answers with it: wait for the line before stopping the service.
    """
    log = ""
    for _ in range(tries):
        log = (tmp_path / "serve.log").read_text()
        if text in log:
            return log
        time.sleep(0.1)
    raise AssertionError(f"{text!r} never logged:\n{log[-2000:]}")
