"""In-memory limit on failed log-ins: at most N failures per key in a sliding window.

Keys are strings such as ``"user:ann"`` or ``"addr:127.0.0.1"``; a log-in is refused while any of
its keys is over the limit. The state lives in this process only (one service process per rig).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable

SWEEP_AT_KEYS = 10_000
"""Above this many keys, a failure first drops every key with no failure left in the window."""


class FailureLimiter:
    """Count failures per key in the last ``window_s`` seconds; block a key at ``max_failures``.

    Args:
        max_failures: failures within the window that block a key.
        window_s: length of the sliding window, seconds.
        clock: monotonic time source, seconds (``time.monotonic``; tests pass their own).
    """

    def __init__(
        self,
        max_failures: int,
        window_s: float,
        *,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.max_failures = max_failures
        self.window_s = window_s
        self._clock = clock
        self._failures: dict[str, deque[float]] = {}
        self._lock = threading.Lock()

    def retry_after_s(self, keys: Iterable[str]) -> int:
        """Whole seconds until every key in ``keys`` may try again; 0 when none is blocked."""
        now = self._clock()
        wait = 0.0
        with self._lock:
            for key in keys:
                times = self._prune(key, now)
                if len(times) >= self.max_failures:
                    wait = max(wait, times[0] + self.window_s - now)
        return math.ceil(wait) if wait > 0 else 0

    def fail(self, keys: Iterable[str]) -> None:
        """Count one failure against each of ``keys``."""
        now = self._clock()
        with self._lock:
            if len(self._failures) > SWEEP_AT_KEYS:
                for key in list(self._failures):
                    self._prune(key, now)
            for key in keys:
                times = self._failures.setdefault(key, deque(maxlen=self.max_failures))
                times.append(now)

    def forget(self, keys: Iterable[str]) -> None:
        """Clear the failures of ``keys`` (after a successful log-in)."""
        with self._lock:
            for key in keys:
                self._failures.pop(key, None)

    def _prune(self, key: str, now: float) -> deque[float]:
        """The failures of ``key`` inside the window (dropping older ones, and empty keys)."""
        times = self._failures.get(key)
        if times is None:
            return deque()
        while times and times[0] <= now - self.window_s:
            times.popleft()
        if not times:
            del self._failures[key]
        return times
