"""The worker's progress (time left from the rate so far, on its own clock) and exit messages."""

from __future__ import annotations

import signal
from collections.abc import Iterator
from pathlib import Path

import pytest

from backend.jobs.runner import exit_message
from backend.jobs.worker import ProgressWriter
from calib_store import jobs
from calib_store.db import Store, open_store


@pytest.fixture
def store(tmp_path: Path) -> Iterator[Store]:
    opened = open_store(tmp_path)
    yield opened
    opened.close()


def test_progress_estimates_the_time_left(store: Store) -> None:
    with store.transaction() as session:
        job_id = jobs.create_job(session, "stereo", {}, created_by="ann").id
        jobs.start_job(session, job_id)
    now = [100.0]
    progress = ProgressWriter(store, job_id, clock=lambda: now[0])
    progress("unpack", 0.0)
    with store.sessions() as session:
        job = jobs.get_job(session, job_id)
        assert (job.stage, job.percent, job.eta_s) == ("unpack", 0.0, None)
    now[0] = 110.0
    progress("detect 5/13", 0.25)
    with store.sessions() as session:
        job = jobs.get_job(session, job_id)
        assert (job.stage, job.percent) == ("detect 5/13", 25.0)
        assert job.eta_s == pytest.approx(30.0)  # 10 s for a quarter: 30 s to go


def test_exit_messages_name_the_signal_or_status() -> None:
    assert exit_message(-signal.SIGKILL) == (
        "the worker process was killed by SIGKILL before the job finished"
    )
    assert exit_message(3) == "the worker process exited with status 3 before the job finished"
