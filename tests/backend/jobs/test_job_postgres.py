"""A stereo job on a PostgreSQL store: the worker finds the database from what its stdin says."""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest

from calib_store import versions
from calib_store.db import open_store
from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, login
from tests.backend.jobs.jobs_app import stereo_job, upload, wait_job, zip_folder
from tests.backend.service_helpers import app_settings, running_app
from tests.calib_store.pg_server import postgres_base, postgres_url

__all__ = ["postgres_base", "postgres_url"]


@pytest.mark.slow
def test_a_stereo_job_on_postgresql(tmp_path: Path, postgres_url: str, opencv_pairs: Path) -> None:
    settings = app_settings(
        tmp_path, admin_password=ADMIN_PASSWORD, database_url=postgres_url, live=False
    )
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=60) as client:
        admin = login(client, "admin", ADMIN_PASSWORD)
        response = upload(client, admin, zip_folder(opencv_pairs, only="*0[1-5].jpg"))
        assert response.status_code == 201, response.text
        job = stereo_job(client, admin, response.json()["dataset"], medium="water")
        job = wait_job(client, admin, job["id"], lambda j: j["state"] != "queued", "a start")
        job = wait_job(client, admin, job["id"], lambda j: j["state"] != "running", "an end")
    assert job["state"] == "finished", job
    store = open_store(tmp_path / "pg-blobs", url=postgres_url, migrate=False)
    with store.sessions() as session:
        version = versions.get_version(session, job["result_version_id"])
        assert (version.kind, version.medium, version.state) == ("stereo", "water", "draft")
        assert version.metrics["views_used"]
    store.close()
