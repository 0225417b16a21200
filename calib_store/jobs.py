"""Calibration jobs: create, start, progress, finish, fail, cancel, list, and the restart sweep.

A job moves ``queued -> running -> finished | failed | cancelled`` (``queued -> cancelled`` too);
a job in a final state never moves again. Every function works in the caller's session and
transaction and changes a job only when it is in the state the change starts from, so a worker
that finishes just as an operator cancels cannot undo the cancel: whichever commits first wins
and the other is told (``None``, or ``finish`` raising). ``fail_interrupted`` runs at service
start: a job queued or running when the service stopped is failed, never silently lost.
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from calib_store.db import StoreError
from calib_store.models import JOB_KINDS, JOB_STATES, Job, utc_now

ACTIVE = ("queued", "running")
"""States of a job that has not ended."""

INTERRUPTED = "interrupted by a service restart"
"""The error of a job that was queued or running when the service stopped."""


def create_job(session: Session, kind: str, inputs: dict[str, Any], *, created_by: str) -> Job:
    """A new queued job.

    Raises:
        StoreError: an unknown kind, inputs not a JSON object, or no ``created_by``.
    """
    if kind not in JOB_KINDS:
        raise StoreError(f"job kind must be one of {', '.join(JOB_KINDS)}, got {kind!r}")
    if not isinstance(inputs, dict):
        raise StoreError("the inputs of a job must be a JSON object")
    if not created_by:
        raise StoreError("a job needs created_by (a user name)")
    job = Job(kind=kind, state="queued", created_by=created_by, inputs=dict(inputs), error="")
    job.stage, job.percent = "queued", 0.0
    session.add(job)
    session.flush()
    return job


def get_job(session: Session, job_id: int) -> Job:
    """The job with this id.

    Raises:
        StoreError: no such job.
    """
    job = session.get(Job, job_id)
    if job is None:
        raise StoreError(f"no job {job_id}")
    return job


def _move(session: Session, job_id: int, states: tuple[str, ...], **values: Any) -> Job | None:
    """Set ``values`` on the job if its state is in ``states``; the job, or None if it was not."""
    result = session.execute(
        update(Job).where(Job.id == job_id, Job.state.in_(states)).values(**values)
    )
    session.flush()
    if not result.rowcount:  # type: ignore[attr-defined]
        return None
    job = get_job(session, job_id)
    session.refresh(job)
    return job


def start_job(session: Session, job_id: int) -> Job | None:
    """Mark a queued job running (now); None when it is no longer queued (cancelled)."""
    return _move(
        session, job_id, ("queued",), state="running", started_at=utc_now(), stage="starting"
    )


def set_worker(session: Session, job_id: int, pid: int) -> Job | None:
    """Record the process id of a running job's worker; None when it is no longer running."""
    return _move(session, job_id, ("running",), worker_pid=pid)


def update_progress(
    session: Session, job_id: int, stage: str, percent: float, *, eta_s: float | None = None
) -> Job | None:
    """Record a running job's progress (stage, 0-100 %, seconds left); None if not running."""
    percent = min(100.0, max(0.0, float(percent)))
    return _move(session, job_id, ("running",), stage=stage[:40], percent=percent, eta_s=eta_s)


def finish_job(session: Session, job_id: int, version_id: int | None) -> Job:
    """Mark a running job finished with its result version (in the transaction that saved it).

    Raises:
        StoreError: the job is not running any more (cancelled or failed meanwhile): the caller's
            transaction must roll back, so its result is not kept.
    """
    job = _move(
        session,
        job_id,
        ("running",),
        state="finished",
        finished_at=utc_now(),
        stage="done",
        percent=100.0,
        eta_s=0.0,
        result_version_id=version_id,
    )
    if job is None:
        state = get_job(session, job_id).state
        raise StoreError(f"job {job_id} is {state}, not running: its result is not kept")
    return job


def fail_job(session: Session, job_id: int, error: str) -> Job | None:
    """Mark a queued or running job failed with ``error``; None when it had already ended."""
    return _move(
        session, job_id, ACTIVE, state="failed", finished_at=utc_now(), eta_s=None, error=error
    )


def cancel_job(session: Session, job_id: int) -> Job | None:
    """Mark a queued or running job cancelled; None when it had already ended.

    Raises:
        StoreError: no such job.
    """
    get_job(session, job_id)
    return _move(
        session,
        job_id,
        ACTIVE,
        state="cancelled",
        finished_at=utc_now(),
        eta_s=None,
        error="cancelled",
    )


def list_jobs(
    session: Session, *, state: str | None = None, kind: str | None = None, limit: int = 100
) -> list[Job]:
    """Jobs, newest first, optionally of one state or kind.

    Raises:
        StoreError: an unknown state or kind.
    """
    query = select(Job).order_by(Job.id.desc()).limit(limit)
    if state is not None:
        if state not in JOB_STATES:
            raise StoreError(f"job state must be one of {', '.join(JOB_STATES)}, got {state!r}")
        query = query.where(Job.state == state)
    if kind is not None:
        if kind not in JOB_KINDS:
            raise StoreError(f"job kind must be one of {', '.join(JOB_KINDS)}, got {kind!r}")
        query = query.where(Job.kind == kind)
    return list(session.scalars(query))


def queued_jobs(session: Session) -> list[int]:
    """Ids of the queued jobs, oldest first."""
    return list(session.scalars(select(Job.id).where(Job.state == "queued").order_by(Job.id)))


def fail_interrupted(session: Session) -> list[int]:
    """Fail every queued or running job (``INTERRUPTED``): call once at service start.

    Returns:
        The ids of the jobs failed.
    """
    ids = list(session.scalars(select(Job.id).where(Job.state.in_(ACTIVE)).order_by(Job.id)))
    if ids:
        session.execute(
            update(Job)
            .where(Job.id.in_(ids))
            .values(state="failed", finished_at=utc_now(), eta_s=None, error=INTERRUPTED)
        )
        session.flush()
    return ids


def job_dict(job: Job) -> dict[str, Any]:
    """The job as JSON (times ISO 8601 UTC)."""

    def iso(value: Any) -> str | None:
        return None if value is None else value.isoformat().replace("+00:00", "Z")

    return {
        "id": job.id,
        "kind": job.kind,
        "state": job.state,
        "created_by": job.created_by,
        "created_at": iso(job.created_at),
        "started_at": iso(job.started_at),
        "finished_at": iso(job.finished_at),
        "stage": job.stage,
        "percent": job.percent,
        "eta_s": job.eta_s,
        "inputs": job.inputs,
        "worker_pid": job.worker_pid,
        "result_version_id": job.result_version_id,
        "error": job.error,
    }
