"""Runs calibration jobs in worker processes, one or a few at a time, off the event loop.

``JobRunner`` owns a thread that starts queued jobs (oldest first, at most ``parallel`` at once)
as ``python -m backend.jobs.worker JOB_ID`` child processes: plain subprocesses, not
``multiprocessing`` (which would re-run the service's main script in the child, as
``backend/live/cloud_worker.py`` explains), so a solve holding the GIL or crashing never touches
the service. The worker writes its progress to the job's row; the thread watches its children,
publishes every change of a job (``{"type": "job", "job": {...}}``) to ``publish`` (the monitor's
live hub, so WebSocket clients of ``/api/ws/telemetry`` see it), and fails the job of a worker
that ended without finishing it (killed from outside: "killed by SIGKILL"). ``cancel`` marks
a job cancelled and kills its worker. Each worker's stdin stays open: if this process dies, the
pipe closes and the worker exits without saving (``backend.jobs.worker``). At start,
``fail_interrupted`` fails what a previous service left queued or running; at stop, running
workers are killed and their jobs failed.
"""

from __future__ import annotations

import json
import logging
import signal
import subprocess
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from calib_store import jobs
from calib_store.db import Store

log = logging.getLogger(__name__)

POLL_S = 0.2
"""How often the runner looks at its workers and the queue, seconds."""

STOPPED = "interrupted: the service stopped"
"""The error of a job whose worker the service killed on its way down."""

Publish = Callable[[dict[str, Any]], None]


@dataclass
class _Worker:
    process: subprocess.Popen[bytes]
    seen: dict[str, Any]


def exit_message(returncode: int) -> str:
    """Why a worker that did not finish its job ended, in one line."""
    if returncode < 0:
        try:
            name = signal.Signals(-returncode).name
        except ValueError:
            name = f"signal {-returncode}"
        return f"the worker process was killed by {name} before the job finished"
    return f"the worker process exited with status {returncode} before the job finished"


class JobRunner:
    """Starts, watches and cancels job workers (see the module docstring).

    Args:
        store: the service's store.
        database_url: the store's database URL for the workers (None: SQLite in the data dir).
        parallel: jobs run at once (1 or 2 on a rig's computer).
        publish: called with every job change (from the runner's thread).
    """

    def __init__(
        self,
        store: Store,
        *,
        database_url: str | None = None,
        parallel: int = 1,
        publish: Publish | None = None,
    ) -> None:
        self.store = store
        self.database_url = database_url
        self.parallel = max(1, parallel)
        self.publish = publish or (lambda message: None)
        self._workers: dict[int, _Worker] = {}
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> list[int]:
        """Fail what a previous service left unfinished, then start the runner's thread.

        Returns:
            The ids of the jobs failed as interrupted.
        """
        with self.store.transaction() as session:
            interrupted = jobs.fail_interrupted(session)
        if interrupted:
            log.warning("jobs %s were interrupted by a service restart: failed", interrupted)
        self._thread = threading.Thread(target=self._run, name="jobs", daemon=True)
        self._thread.start()
        return interrupted

    def stop(self) -> None:
        """Kill running workers (their jobs fail), and end the thread."""
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=10)
        with self._lock:
            workers = dict(self._workers)
            self._workers.clear()
        for job_id, worker in workers.items():
            self._kill(worker)
            with self.store.transaction() as session:
                jobs.fail_job(session, job_id, STOPPED)

    def submit(self) -> None:
        """Look at the queue now (a job was just created)."""
        self._wake.set()

    def cancel(self, job_id: int) -> dict[str, Any] | None:
        """Cancel a queued or running job (its worker is killed).

        Returns:
            The job, or None when it had already ended.

        Raises:
            StoreError: no such job.
        """
        with self.store.transaction() as session:
            job = jobs.cancel_job(session, job_id)
            data = None if job is None else jobs.job_dict(job)
        if data is None:
            return None
        with self._lock:
            worker = self._workers.pop(job_id, None)
        if worker is not None:
            self._kill(worker)
        log.info("job %d cancelled", job_id)
        self.publish({"type": "job", "job": data})
        self._wake.set()
        return data

    @property
    def running(self) -> list[int]:
        """Ids of the jobs whose workers run now."""
        with self._lock:
            return sorted(self._workers)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self._watch()
                self._start_queued()
            except Exception:  # the runner must outlive a bad moment of the database
                log.exception("job runner")
            self._wake.wait(POLL_S)
            self._wake.clear()

    def _start_queued(self) -> None:
        with self.store.sessions() as session:
            queued = jobs.queued_jobs(session)
        for job_id in queued:
            with self._lock:
                if len(self._workers) >= self.parallel or self._stop.is_set():
                    return
            with self.store.transaction() as session:
                job = jobs.start_job(session, job_id)
                if job is None:
                    continue  # cancelled meanwhile
            self._launch(job_id)

    def _launch(self, job_id: int) -> None:
        config = {"data_dir": str(self.store.data_dir), "database_url": self.database_url}
        process: subprocess.Popen[bytes] | None = None
        try:
            process = subprocess.Popen(
                [sys.executable, "-m", "backend.jobs.worker", str(job_id)],
                stdin=subprocess.PIPE,
            )
            assert process.stdin is not None
            process.stdin.write((json.dumps(config) + "\n").encode())
            process.stdin.flush()  # kept open: the worker ends when it closes (this process died)
        except OSError as exc:  # no process (or it died at once): the job must not stay running
            log.error("job %d: cannot start its worker: %s", job_id, exc)
            if process is not None:
                process.kill()
                process.wait()
                _close_stdin(process)
            with self.store.transaction() as session:
                jobs.fail_job(session, job_id, f"cannot start the worker process: {exc}")
            return
        with self.store.transaction() as session:
            job = jobs.set_worker(session, job_id, process.pid)
            data = None if job is None else jobs.job_dict(job)
        with self._lock:
            self._workers[job_id] = _Worker(process, {})
        log.info("job %d started: worker pid %d", job_id, process.pid)
        if data is not None:
            self._publish_change(job_id, data)

    def _watch(self) -> None:
        with self._lock:
            workers = dict(self._workers)
        for job_id, worker in workers.items():
            returncode = worker.process.poll()
            if returncode is not None:
                with self._lock:
                    self._workers.pop(job_id, None)
                _close_stdin(worker.process)
                with self.store.transaction() as session:
                    jobs.fail_job(session, job_id, exit_message(returncode))
            with self.store.sessions() as session:
                data = jobs.job_dict(jobs.get_job(session, job_id))
            self._publish_change(job_id, data)

    def _publish_change(self, job_id: int, data: dict[str, Any]) -> None:
        with self._lock:
            worker = self._workers.get(job_id)
        key = {k: data[k] for k in ("state", "stage", "percent", "worker_pid")}
        if worker is not None:
            if worker.seen == key:
                return
            worker.seen = key
        self.publish({"type": "job", "job": data})

    @staticmethod
    def _kill(worker: _Worker) -> None:
        if worker.process.poll() is None:
            worker.process.kill()
        worker.process.wait(timeout=30)
        _close_stdin(worker.process)


def _close_stdin(process: subprocess.Popen[bytes]) -> None:
    if process.stdin is not None:
        try:
            process.stdin.close()
        except OSError:  # the worker is gone: the pipe is broken
            pass
