"""Helpers of the monitor's service tests: users, log-ins, a canister of their own, live clients.

The tests serve their own ``FirmwareSim`` on a pty behind a symlink (``canister``) and give the
app that path as its serial port, so they can heat the canister, pull the cable and plug it back.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any

import httpx
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

from calib_store import users
from calib_store.db import open_store
from hw.serial.firmware_sim import FirmwareSim
from hw.serial.pty_server import PtyServer

PASSWORD = "a long test password"
USERS = {"olga": "operator", "sue": "support"}
TIMEOUT_S = 30.0

Message = dict[str, Any]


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


class LiveClient:
    """A browser's WebSocket to ``/api/ws/telemetry``, read on a thread into ``messages``.

    Args:
        base: the app's base URL (``http://...``).
        access_token: the ``?token=``.
        read: False makes a client that never reads (a stalled browser tab).
    """

    def __init__(self, base: str, access_token: str, *, read: bool = True) -> None:
        url = base.replace("http://", "ws://") + f"/api/ws/telemetry?token={access_token}"
        self._stack = ExitStack()
        self.connection: ClientConnection = self._stack.enter_context(
            connect(url, open_timeout=TIMEOUT_S)
        )
        self.messages: list[Message] = []
        self._changed = threading.Condition()
        self._thread = threading.Thread(target=self._read, daemon=True)
        if read:
            self._thread.start()

    def _read(self) -> None:
        try:
            for text in self.connection:
                with self._changed:
                    self.messages.append(json.loads(text))
                    self._changed.notify_all()
        except ConnectionClosed:
            pass

    def wait(self, match: Callable[[Message], bool], timeout_s: float = TIMEOUT_S) -> Message:
        """The first message (received so far or later) for which ``match`` is true."""
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while True:
                for message in self.messages:
                    if match(message):
                        return message
                remaining = deadline - time.monotonic()
                assert remaining > 0, f"no such message among {len(self.messages)}"
                self._changed.wait(remaining)

    def count(self, type_: str) -> int:
        """Messages of ``type_`` received so far."""
        with self._changed:
            return sum(m["type"] == type_ for m in self.messages)

    def close(self) -> None:
        """Close the connection and stop reading."""
        self._stack.close()
        if self._thread.is_alive():
            self._thread.join(timeout=5)


def alarm_change(change: str, rule: str) -> Callable[[Message], bool]:
    """Matches the live message of alarm ``rule`` taking step ``change`` (raised, cleared ...)."""
    return lambda m: m["type"] == "alarm" and m["change"] == change and m["alarm"]["rule"] == rule
