"""A daemon thread that runs blocking device calls, so a caller can stop waiting for them.

A camera that stops sending can block a driver call (``VideoCapture.grab``, a GigE buffer pop)
for ever. ``DeviceWorker.call`` runs the call on the worker thread and waits at most ``timeout_s``;
a call that overruns leaves the worker stuck, and the worker is then marked broken: the source
reports the device as gone instead of hanging its caller. The thread is a daemon, so a stuck
driver call never keeps the process from exiting.
"""

from __future__ import annotations

import logging
import queue
import threading
from collections.abc import Callable
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from typing import Any, TypeVar

T = TypeVar("T")
log = logging.getLogger(__name__)


class WorkerTimeoutError(Exception):
    """The call did not finish in time (it may still be running on the worker)."""


class DeviceWorker:
    """One daemon thread running submitted calls in order."""

    def __init__(self, name: str) -> None:
        self._jobs: queue.SimpleQueue[tuple[Callable[[], Any], Future[Any]] | None] = (
            queue.SimpleQueue()
        )
        self.stuck = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                return
            function, future = job
            if not future.set_running_or_notify_cancel():
                continue
            try:
                future.set_result(function())
            except BaseException as exc:  # handed to the caller through the future
                future.set_exception(exc)

    def submit(self, function: Callable[[], T]) -> Future[T]:
        """Queue ``function`` for the worker thread."""
        future: Future[T] = Future()
        self._jobs.put((function, future))
        return future

    def call(self, function: Callable[[], T], timeout_s: float) -> T:
        """Run ``function`` on the worker and return its result (or raise its exception).

        Raises:
            WorkerTimeoutError: it took longer than ``timeout_s``; the worker is then ``stuck``.
        """
        future = self.submit(function)
        try:
            return future.result(timeout=timeout_s)
        except FutureTimeout:
            if not future.cancel():
                self.stuck = True
            raise WorkerTimeoutError(f"no answer within {timeout_s:g} s") from None

    def close(self, final: Callable[[], Any] | None = None) -> None:
        """Run ``final`` (e.g. releasing the devices) on the worker after any pending call, then
        let the thread end; waits for it only if the worker is not stuck."""
        if final is not None:
            done = self.submit(final)
        self._jobs.put(None)
        if not self.stuck and final is not None:
            error = done.exception()
            if error is not None:
                log.warning("%s: closing failed: %s", self._thread.name, error)
