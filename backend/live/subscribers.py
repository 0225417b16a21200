"""Subscribers of the live pipeline: each callback runs in its own thread, on the newest result.

The pipeline only puts a result in each subscriber's one-slot mailbox; a slow callback misses the
results that came while it ran (counted in ``skipped``), it never holds the pipeline up, and an
exception in it is logged and counted, never propagated.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Generic, TypeVar

log = logging.getLogger(__name__)

T = TypeVar("T")


class Subscription(Generic[T]):
    """One callback and its delivery thread.

    Args:
        callback: called with each delivered item, in the subscription's thread.
        name: the thread's name.

    Attributes:
        delivered: items the callback was called with.
        skipped: items replaced in the mailbox before the callback could take them.
        failures: calls that raised.
    """

    def __init__(self, callback: Callable[[T], object], *, name: str = "live-subscriber") -> None:
        self._callback = callback
        self._cond = threading.Condition()
        self._item: T | None = None
        self._has_item = False
        self._closed = False
        self.delivered = 0
        self.skipped = 0
        self.failures = 0
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def offer(self, item: T) -> None:
        """Put ``item`` in the mailbox (replacing an undelivered one); never blocks for long."""
        with self._cond:
            if self._has_item:
                self.skipped += 1
            self._item, self._has_item = item, True
            self._cond.notify()

    def close(self, timeout: float = 2.0) -> None:
        """Stop the thread (after the call in progress, if any)."""
        with self._cond:
            self._closed = True
            self._cond.notify()
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    @property
    def closed(self) -> bool:
        """True once ``close`` was called."""
        return self._closed

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._has_item and not self._closed:
                    self._cond.wait()
                if self._closed:
                    return
                item, self._item, self._has_item = self._item, None, False
            try:
                self._callback(item)  # type: ignore[arg-type]
                self.delivered += 1
            except Exception:
                self.failures += 1
                log.exception("live pipeline subscriber failed")
