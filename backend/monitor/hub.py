"""Live messages to every connected browser: one bounded queue per client, the oldest dropped.

``Hub.publish(message)`` may be called from any thread (the serial reader's, the alarm
monitor's): it encodes the message to JSON once and hands it to the event loop, which appends it
to every client's queue. A client that reads slower than messages come loses its oldest queued
messages (counted in ``Client.dropped``), so it never holds up the others or the publisher.
"""

from __future__ import annotations

import asyncio
import json
import logging
import threading
from collections import deque
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

log = logging.getLogger(__name__)

CLIENT_QUEUE = 256
"""Messages kept per client (about 50 s of telemetry at 5 Hz)."""


class Client:
    """One subscriber's queue of encoded messages, on the event loop.

    Args:
        size: messages kept; the oldest goes when a new one arrives on a full queue.
    """

    def __init__(self, size: int) -> None:
        self._queue: deque[str] = deque(maxlen=size)
        self._ready = asyncio.Event()
        self.dropped = 0
        """Messages this client lost because it did not keep up."""

    def put(self, text: str) -> None:
        """Queue ``text`` (event-loop thread only)."""
        if len(self._queue) == self._queue.maxlen:
            self.dropped += 1
        self._queue.append(text)
        self._ready.set()

    async def get(self) -> str:
        """The oldest queued message, waiting for one."""
        while not self._queue:
            self._ready.clear()
            await self._ready.wait()
        return self._queue.popleft()


class Hub:
    """Fan-out of JSON messages to WebSocket clients (see the module docstring).

    Args:
        client_queue: messages kept per client.
    """

    def __init__(self, *, client_queue: int = CLIENT_QUEUE) -> None:
        self.client_queue = client_queue
        self._loop: asyncio.AbstractEventLoop | None = None
        self._clients: set[Client] = set()
        self._lock = threading.Lock()
        self.published = 0

    def bind(self, loop: asyncio.AbstractEventLoop) -> None:
        """Deliver on ``loop`` (the application's event loop); before this, messages are dropped."""
        self._loop = loop

    @property
    def clients(self) -> int:
        """Clients connected now."""
        with self._lock:
            return len(self._clients)

    def publish(self, message: dict[str, Any]) -> None:
        """Send ``message`` to every client; callable from any thread, never blocks."""
        loop = self._loop
        if loop is None or not self.clients:
            return
        text = json.dumps(message, allow_nan=False, separators=(",", ":"))
        self.published += 1
        try:
            loop.call_soon_threadsafe(self._deliver, text)
        except RuntimeError:  # the loop is closed: the service is stopping
            pass

    def _deliver(self, text: str) -> None:
        with self._lock:
            clients = list(self._clients)
        for client in clients:
            client.put(text)

    @asynccontextmanager
    async def subscribe(self) -> AsyncIterator[Client]:
        """A new client's queue for the ``async with`` block (call on the event loop)."""
        client = Client(self.client_queue)
        with self._lock:
            self._clients.add(client)
        try:
            yield client
        finally:
            with self._lock:
                self._clients.discard(client)
            if client.dropped:
                log.info("a live client left after losing %d messages", client.dropped)
