"""A service restart: jobs the previous service left queued or running are failed, never lost."""

from __future__ import annotations

from pathlib import Path

import httpx

from calib_store import jobs
from calib_store.db import open_store
from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, login
from tests.backend.service_helpers import app_settings, running_app


def test_jobs_left_running_or_queued_are_failed_as_interrupted(tmp_path: Path) -> None:
    settings = app_settings(tmp_path, admin_password=ADMIN_PASSWORD, live=False)
    store = open_store(settings.data_dir)
    with store.transaction() as session:
        running = jobs.create_job(session, "stereo", {"dataset": 1}, created_by="ann").id
        jobs.start_job(session, running)
        jobs.set_worker(session, running, 999999)
        queued = jobs.create_job(session, "stereo", {"dataset": 1}, created_by="ann").id
        done = jobs.create_job(session, "stereo", {"dataset": 1}, created_by="ann").id
        jobs.start_job(session, done)
        jobs.finish_job(session, done, None)
    store.close()
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=30) as client:
        admin = login(client, "admin", ADMIN_PASSWORD)
        listed = {j["id"]: j for j in client.get("/api/jobs", headers=admin).json()}
    for job_id in (running, queued):
        assert listed[job_id]["state"] == "failed"
        assert listed[job_id]["error"] == "interrupted by a service restart"
        assert listed[job_id]["finished_at"]
    assert listed[done]["state"] == "finished" and listed[done]["error"] == ""
