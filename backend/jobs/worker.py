"""A job's worker process: ``python -m backend.jobs.worker JOB_ID``, started by the runner.

The store to use comes as one JSON line on stdin, ``{"data_dir": ..., "database_url": ...}``
(not the command line, where a database password would show in ``ps``). The worker runs the job,
writes its progress (stage, percent, estimated seconds left) to the job's row, and saves its
result in one transaction with the job's end; on an error it fails the job with a one-line message
and exits 1. It ignores Ctrl-C (the terminal's SIGINT reaches the whole process group): the
service's runner ends it (SIGKILL) when the job is cancelled or the service stops. The service
keeps the worker's stdin open; when it closes (the service died, even by SIGKILL) the worker
exits at once with ``ABANDONED``, saving nothing: the next service start fails the job.
"""

from __future__ import annotations

import json
import logging
import os
import re
import signal
import sys
import threading
import time
from collections.abc import Callable

from backend.log_format import IsoFormatter
from calib_store import jobs
from calib_store.db import Store, open_store

log = logging.getLogger("backend.jobs.worker")  # not __name__: "__main__" in the worker process

ABANDONED = 3
"""Exit status of a worker whose service went away (its stdin closed) before the job ended."""

STEP_COUNTER = re.compile(r"\s*\d+/\d+$")
"""The ``K/N`` at the end of a stage's name (``detect 3/17``)."""

WORKER_FORMAT = "%(asctime)s %(levelname)s %(name)s: job worker: %(message)s"
"""A worker's log line on the service's stderr (``backend.log_format``, marked as a worker's)."""


class ProgressWriter:
    """Writes a job's progress to the store, with the time left from the rate so far.

    Args:
        store: the store.
        job_id: the job.
        clock: seconds, monotonic.
    """

    def __init__(
        self, store: Store, job_id: int, *, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self.store, self.job_id, self.clock = store, job_id, clock
        self.t0 = clock()
        self._stage = ""

    def __call__(self, stage: str, fraction: float) -> None:
        """Record ``stage`` at ``fraction`` (0-1) of the job; log one INFO line per stage.

        A stage's steps (``detect 3/17``, ``S=-2 detect 3/17``) are one stage in the log
        (``detect``, ``S=-2 detect``): the service's stderr gets a line per stage, not per pair.
        """
        name = STEP_COUNTER.sub("", stage)
        if name != self._stage:
            self._stage = name
            log.info("job %d: %s", self.job_id, name)
        elapsed = self.clock() - self.t0
        eta = elapsed * (1.0 - fraction) / fraction if fraction > 0.01 else None
        with self.store.transaction() as session:
            jobs.update_progress(session, self.job_id, stage, 100.0 * fraction, eta_s=eta)


def run_job(store: Store, job_id: int) -> int:
    """Run job ``job_id`` to its end; the exit status (0 finished, 1 failed)."""
    from backend.jobs.kinds import run_kind

    try:
        version_id = run_kind(store, job_id, ProgressWriter(store, job_id))
    except Exception as exc:  # every failure becomes the job's one-line error
        message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        log.warning("job %d failed: %s", job_id, message)
        with store.transaction() as session:
            jobs.fail_job(session, job_id, message)
        return 1
    log.info("job %d finished: version %d", job_id, version_id)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the worker process."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(IsoFormatter(WORKER_FORMAT))
    logging.basicConfig(level=logging.INFO, handlers=[handler])
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1 or not args[0].isdigit():
        log.error("usage: python -m backend.jobs.worker JOB_ID (store settings on stdin)")
        return 2
    config = json.loads(sys.stdin.buffer.readline())
    threading.Thread(target=_exit_with_the_service, name="stdin", daemon=True).start()
    store = open_store(config["data_dir"], url=config.get("database_url"), migrate=False)
    try:
        return run_job(store, int(args[0]))
    finally:
        store.close()


def _exit_with_the_service() -> None:
    """Wait for the end of stdin (the service closed it or died), then end the process."""
    while os.read(0, 4096):  # the raw descriptor: a buffered read would block the exit
        pass
    log.warning("the service went away: the job is abandoned, nothing is saved")
    os._exit(ABANDONED)


if __name__ == "__main__":
    sys.exit(main())
