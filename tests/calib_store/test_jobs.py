"""The jobs table (migration 0004) and ``calib_store.jobs``: states, progress, the restart sweep
(SQLite and PostgreSQL)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from alembic import command
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import Engine, inspect, text
from sqlalchemy.exc import IntegrityError

from calib_store import jobs, versions
from calib_store.db import Store, StoreError, alembic_config, make_engine, sqlite_url
from calib_store.models import Base
from tests.calib_store.store_docs import stereo_doc

INPUTS = {"dataset": 1, "cols": 9, "rows": 6, "square_m": 0.025}


@pytest.fixture(params=["sqlite", "postgresql"])
def engine(request: pytest.FixtureRequest, tmp_path: Path) -> Engine:
    if request.param == "postgresql":
        return make_engine(request.getfixturevalue("postgres_url"))
    return make_engine(sqlite_url(tmp_path))


def test_0004_from_empty_and_from_0003_with_data(engine: Engine) -> None:
    config = alembic_config(engine)
    command.upgrade(config, "0003")
    with engine.begin() as connection:
        connection.execute(
            text(
                "INSERT INTO rigs (name, cameras, notes, created_at) "
                "VALUES ('tank', '{}', '', '2026-01-01 00:00:00')"
            )
        )
        connection.execute(
            text(
                "INSERT INTO calibration_versions (rig_id, kind, medium, parameters, metrics, "
                "created_by, created_at, notes, code_version, state, method) VALUES (1, 'stereo', "
                "'air', :doc, '{}', 'ann', '2026-01-01 00:00:00', '', '', 'draft', 'chessboard')"
            ),
            {"doc": json.dumps(stereo_doc())},
        )
    command.upgrade(config, "head")
    with engine.connect() as connection:
        context = MigrationContext.configure(connection, opts={"compare_type": True})
        assert compare_metadata(context, Base.metadata) == []
        assert connection.execute(text("SELECT count(*) FROM calibration_versions")).scalar() == 1
    with engine.begin() as connection:
        connection.execute(
            text(
                "INSERT INTO jobs (kind, state, created_by, created_at, stage, percent, inputs, "
                "error, result_version_id) VALUES ('stereo', 'finished', 'ann', "
                "'2026-01-01 00:00:00', 'done', 100, '{}', '', 1)"
            )
        )
    for bad in ("kind", "state"):
        values = {"kind": "stereo", "state": "queued", bad: "nonsense"}
        with pytest.raises(IntegrityError), engine.begin() as connection:
            connection.execute(
                text(
                    "INSERT INTO jobs (kind, state, created_by, created_at, stage, percent, "
                    "inputs, error) VALUES (:kind, :state, 'ann', '2026-01-01 00:00:00', '', 0, "
                    "'{}', '')"
                ),
                values,
            )
    command.downgrade(config, "0003")
    with engine.connect() as connection:
        assert "jobs" not in inspect(connection).get_table_names()
        assert connection.execute(text("SELECT count(*) FROM calibration_versions")).scalar() == 1
    command.upgrade(config, "head")
    engine.dispose()


def test_a_job_runs_through_its_states(any_store: Store) -> None:
    with any_store.transaction() as session:
        job = jobs.create_job(session, "stereo", INPUTS, created_by="ann")
        assert (job.state, job.stage, job.percent, job.error) == ("queued", "queued", 0.0, "")
        assert jobs.update_progress(session, job.id, "detect", 10.0) is None  # not running yet
        started = jobs.start_job(session, job.id)
        assert started is not None and started.state == "running" and started.started_at
        assert jobs.start_job(session, job.id) is None
        assert jobs.set_worker(session, job.id, 4321) is not None
        progressed = jobs.update_progress(session, job.id, "detect 3/13", 150.0, eta_s=4.5)
        assert progressed is not None
        assert (progressed.stage, progressed.percent, progressed.eta_s) == ("detect 3/13", 100, 4.5)
        version = versions.save_version(
            session, "tank", "stereo", "air", stereo_doc(), created_by="ann"
        )
        done = jobs.finish_job(session, job.id, version.id)
        assert (done.state, done.result_version_id, done.percent) == ("finished", version.id, 100)
        assert jobs.fail_job(session, job.id, "late") is None
        assert jobs.cancel_job(session, job.id) is None
        data = jobs.job_dict(done)
    assert data["state"] == "finished" and data["inputs"] == INPUTS
    assert data["created_at"].endswith("Z") and data["worker_pid"] == 4321


def test_a_cancelled_job_cannot_be_finished_by_its_worker(any_store: Store) -> None:
    with any_store.transaction() as session:
        job_id = jobs.create_job(session, "stereo", INPUTS, created_by="ann").id
        jobs.start_job(session, job_id)
        cancelled = jobs.cancel_job(session, job_id)
        assert cancelled is not None and cancelled.state == "cancelled"
        assert cancelled.finished_at is not None
        with pytest.raises(StoreError, match="is cancelled, not running"):
            jobs.finish_job(session, job_id, None)
        assert jobs.update_progress(session, job_id, "solve", 90) is None
        queued = jobs.create_job(session, "stereo", INPUTS, created_by="ann").id
        assert jobs.cancel_job(session, queued) is not None
        assert jobs.start_job(session, queued) is None
        with pytest.raises(StoreError, match="no job 999"):
            jobs.cancel_job(session, 999)


def test_fail_interrupted_fails_queued_and_running_jobs_only(any_store: Store) -> None:
    with any_store.transaction() as session:
        queued = jobs.create_job(session, "stereo", INPUTS, created_by="ann").id
        running = jobs.create_job(session, "stereo", INPUTS, created_by="ann").id
        jobs.start_job(session, running)
        failed = jobs.create_job(session, "stereo", INPUTS, created_by="ann").id
        jobs.fail_job(session, failed, "board never found")
    with any_store.transaction() as session:
        assert jobs.fail_interrupted(session) == [queued, running]
    with any_store.sessions() as session:
        listed = {j.id: j for j in jobs.list_jobs(session)}
        assert [j.id for j in jobs.list_jobs(session)] == [failed, running, queued]
        assert {listed[queued].error, listed[running].error} == {jobs.INTERRUPTED}
        assert listed[failed].error == "board never found"
        assert jobs.queued_jobs(session) == []
        assert len(jobs.list_jobs(session, state="failed", kind="stereo")) == 3
        with pytest.raises(StoreError, match="job state must be one of"):
            jobs.list_jobs(session, state="lost")
    with any_store.transaction() as session:
        assert jobs.fail_interrupted(session) == []


def test_bad_jobs_are_refused(any_store: Store) -> None:
    with any_store.transaction() as session:
        with pytest.raises(StoreError, match="job kind must be one of"):
            jobs.create_job(session, "magic", INPUTS, created_by="ann")
        with pytest.raises(StoreError, match="created_by"):
            jobs.create_job(session, "stereo", INPUTS, created_by="")
        with pytest.raises(StoreError, match="JSON object"):
            jobs.create_job(session, "stereo", [], created_by="ann")  # type: ignore[arg-type]
