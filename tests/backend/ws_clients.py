"""WebSocket clients of the running app, read on a thread as a browser tab would.

``WsReader`` keeps every JSON text message it receives (binary messages, the live stream's JPEG
images, are counted and dropped), so a test can wait for a message that came before or after it
asked. ``ws_url`` builds the ``ws://`` address of a route with the ``?token=`` of a log-in.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from typing import Any

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

TIMEOUT_S = 30.0

Message = dict[str, Any]


def ws_url(base: str, path: str, headers: dict[str, str], **query: object) -> str:
    """``ws://HOST:PORT/PATH?token=...&key=value`` for the user of ``headers`` (a bearer)."""
    token = headers["Authorization"].removeprefix("Bearer ")
    extra = "".join(f"&{key}={value}" for key, value in query.items())
    return base.replace("http://", "ws://") + f"{path}?token={token}{extra}"


class WsReader:
    """One WebSocket connection, its JSON text messages collected into ``messages`` on a thread.

    Args:
        url: the ``ws://`` URL, with its ``?token=``.
        read: False makes a client that never reads (a stalled browser tab).
    """

    def __init__(self, url: str, *, read: bool = True) -> None:
        self.connection: ClientConnection = connect(url, open_timeout=TIMEOUT_S)
        self.messages: list[Message] = []
        self.binary = 0
        self._changed = threading.Condition()
        self._thread = threading.Thread(target=self._read, daemon=True)
        if read:
            self._thread.start()

    def __enter__(self) -> WsReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _read(self) -> None:
        try:
            for data in self.connection:
                with self._changed:
                    if isinstance(data, bytes):
                        self.binary += 1
                    else:
                        self.messages.append(json.loads(data))
                    self._changed.notify_all()
        except ConnectionClosed:
            pass

    def wait(
        self,
        match: Callable[[Message], bool],
        timeout_s: float = TIMEOUT_S,
        *,
        after: int = 0,
    ) -> Message:
        """The first message from index ``after`` on (received so far or later) that matches."""
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while True:
                for message in self.messages[after:]:
                    if match(message):
                        return message
                remaining = deadline - time.monotonic()
                assert remaining > 0, f"no such message among {len(self.messages)}"
                self._changed.wait(remaining)

    def mark(self) -> int:
        """How many messages came so far (for ``wait(after=...)``: only later ones)."""
        with self._changed:
            return len(self.messages)

    def of_type(self, type_: str) -> list[Message]:
        """The messages of ``type_`` received so far, in order."""
        with self._changed:
            return [m for m in self.messages if m["type"] == type_]

    def count(self, type_: str) -> int:
        """Messages of ``type_`` received so far."""
        return len(self.of_type(type_))

    def close(self) -> None:
        """Close the connection and stop reading."""
        self.connection.close()
        if self._thread.is_alive():
            self._thread.join(timeout=5)
