"""Helpers of the monitor's service tests: users, log-ins, a canister of their own, live clients.

The tests serve their own ``FirmwareSim`` on a pty behind a symlink (``canister``) and give the
app that path as its serial port, so they can heat the canister, pull the cable and plug it back.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx

from calib_store import users
from calib_store.db import open_store
from hw.serial.firmware_sim import FirmwareSim
from hw.serial.pty_server import PtyServer
from tests.backend.ws_clients import Message, WsReader

PASSWORD = "a long test password"
USERS = {"olga": "operator", "sue": "support"}
TIMEOUT_S = 30.0


def seed_users(data_dir: Path) -> None:
    """Create the users of ``USERS`` (password ``PASSWORD``) in the store under ``data_dir``."""
    store = open_store(data_dir)
    try:
        with store.transaction() as session:
            for name, role in USERS.items():
                users.add_user(session, name, role, PASSWORD, by="test")
    finally:
        store.close()


def token(base: str, name: str) -> str:
    """A log-in token of user ``name``."""
    response = httpx.post(
        base + "/api/auth/login", json={"username": name, "password": PASSWORD}, timeout=TIMEOUT_S
    )
    response.raise_for_status()
    return str(response.json()["access_token"])


def bearer(value: str) -> dict[str, str]:
    """The ``Authorization`` header of a token."""
    return {"Authorization": f"Bearer {value}"}


@contextmanager
def canister(tmp_path: Path, **sim_options: Any) -> Iterator[PtyServer]:
    """A ``FirmwareSim(**sim_options)`` served on a pty, reachable at ``server.device_path``."""
    server = PtyServer(FirmwareSim(**sim_options), link_path=str(tmp_path / "canister"))
    server.start()
    try:
        yield server
    finally:
        server.close()


def poll(
    read: Callable[[], Any], until: Callable[[Any], bool], timeout_s: float = TIMEOUT_S
) -> Any:
    """``read()`` again until ``until(value)``; returns that value (fails after ``timeout_s``)."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = read()
        if until(value):
            return value
        assert time.monotonic() < deadline, f"timed out; last value: {value!r}"
        time.sleep(0.05)


class LiveClient(WsReader):
    """A browser's WebSocket to ``/api/ws/telemetry`` (``tests.backend.ws_clients.WsReader``).

    Args:
        base: the app's base URL (``http://...``).
        access_token: the ``?token=``.
        read: False makes a client that never reads (a stalled browser tab).
    """

    def __init__(self, base: str, access_token: str, *, read: bool = True) -> None:
        url = base.replace("http://", "ws://") + f"/api/ws/telemetry?token={access_token}"
        super().__init__(url, read=read)


def alarm_change(change: str, rule: str) -> Callable[[Message], bool]:
    """Matches the live message of alarm ``rule`` taking step ``change`` (raised, cleared ...)."""
    return lambda m: m["type"] == "alarm" and m["change"] == change and m["alarm"]["rule"] == rule
