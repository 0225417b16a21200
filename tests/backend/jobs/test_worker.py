"""The worker process on its own: a job run to its end, and a worker whose service went away."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from pathlib import Path
from typing import IO

import pytest

from backend.jobs.stereo import StereoInputs
from backend.jobs.uploads import store_upload
from backend.jobs.worker import ABANDONED
from calib_store import jobs
from calib_store.db import Store, open_store
from tests.backend.jobs.jobs_app import HANG_S, POLL_S, zip_folder


def _running_job(store: Store, opencv_pairs: Path) -> int:
    upload = store_upload(store, zip_folder(opencv_pairs, only="*0[1-4].jpg"), max_bytes=2**24)
    inputs = StereoInputs(upload.dataset_id, 9, 6, 0.025, "air", None, "tank")
    with store.transaction() as session:
        job_id = jobs.create_job(session, "stereo", inputs.__dict__, created_by="ann").id
        jobs.start_job(session, job_id)
    return job_id


def _worker(store: Store, job_id: int, stderr: IO[bytes] | None = None) -> subprocess.Popen[bytes]:
    process = subprocess.Popen(
        [sys.executable, "-m", "backend.jobs.worker", str(job_id)],
        stdin=subprocess.PIPE,
        stderr=stderr,
    )
    assert process.stdin is not None
    process.stdin.write(json.dumps({"data_dir": str(store.data_dir)}).encode() + b"\n")
    process.stdin.flush()
    return process


@pytest.mark.slow
def test_a_worker_runs_its_job_and_saves_the_version(tmp_path: Path, opencv_pairs: Path) -> None:
    store = open_store(tmp_path)
    job_id = _running_job(store, opencv_pairs)
    with (tmp_path / "worker.log").open("wb") as log:
        process = _worker(store, job_id, stderr=log)
        assert process.wait(timeout=HANG_S) == 0
    with store.sessions() as session:
        job = jobs.get_job(session, job_id)
        assert (job.state, job.percent, job.stage) == ("finished", 100.0, "done")
        assert job.result_version_id is not None
        version_id = job.result_version_id
    store.close()
    # the service's stderr gets one line per stage (not one per pair), with time and level
    lines = (tmp_path / "worker.log").read_text().splitlines()
    messages = [line.split(": job worker: ", 1)[1] for line in lines]
    stages = [f"job {job_id}: {stage}" for stage in ("unpack", "detect", "solve", "save")]
    assert messages == [*stages, f"job {job_id} finished: version {version_id}"]
    for line in lines:
        assert re.match(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}[+-]\d\d:\d\d INFO backend\.", line)


@pytest.mark.slow
def test_a_worker_whose_service_went_away_saves_nothing(tmp_path: Path, opencv_pairs: Path) -> None:
    store = open_store(tmp_path)
    job_id = _running_job(store, opencv_pairs)
    process = _worker(store, job_id)
    deadline = time.monotonic() + HANG_S
    while True:  # wait for the worker to be at work
        with store.sessions() as session:
            if jobs.get_job(session, job_id).stage != "starting":
                break
        assert process.poll() is None and time.monotonic() < deadline
        time.sleep(POLL_S)
    assert process.stdin is not None
    process.stdin.close()  # what the kernel does when the service dies
    assert process.wait(timeout=HANG_S) == ABANDONED
    with store.sessions() as session:
        job = jobs.get_job(session, job_id)
        assert job.state == "running" and job.result_version_id is None  # failed at next start
    store.close()
