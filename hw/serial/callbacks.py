"""A list of subscriber callbacks that a failing subscriber cannot break."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Generic, TypeVar

T = TypeVar("T")


class Callbacks(Generic[T]):
    """Subscribers of one kind of event; ``emit`` calls each in turn on the caller's thread.

    An exception raised by a callback is logged (with its traceback) and counted in ``errors``; the
    other callbacks still run and ``emit`` never raises.

    Args:
        logger: where failures are logged.
        what: what the callbacks receive, for the log message.
    """

    def __init__(self, logger: logging.Logger, what: str) -> None:
        self._logger = logger
        self._what = what
        self._callbacks: list[Callable[[T], None]] = []
        self._lock = threading.Lock()
        self.errors = 0

    def add(self, callback: Callable[[T], None]) -> None:
        """Subscribe ``callback``."""
        with self._lock:
            self._callbacks.append(callback)

    def emit(self, value: T) -> None:
        """Call every subscriber with ``value``."""
        with self._lock:
            callbacks = list(self._callbacks)
        for callback in callbacks:
            try:
                callback(value)
            except Exception:
                self.errors += 1
                self._logger.exception("%s callback %r failed", self._what, callback)
