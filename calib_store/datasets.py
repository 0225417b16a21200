"""Datasets as a list: newest first, each with its file names, the jobs that ran on it and the
versions made from it.

A version is made from a dataset when the dataset is the version's own (``Version.dataset_id``:
the files it was solved from, copied by its job or import) or when the job that saved the
version ran on it (a job's ``inputs["dataset"]``, or a verged job's ``inputs["positions"][i]
["dataset"]``). The jobs' inputs are JSON, so the jobs are read once per call and matched here.
"""

from __future__ import annotations

import datetime
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session, selectinload

from calib_store.db import StoreError
from calib_store.models import Dataset, Job, Version


@dataclass(frozen=True)
class DatasetRow:
    """A dataset and what it served.

    Attributes:
        id: the dataset's id.
        created_at: when it was stored (UTC).
        notes: where it comes from (``"capture session 3 by operator: 12 pairs at S=-2"``,
            ``"upload of spots.zip by operator"``, ``"stereo job 7 ...: inputs"``).
        files: its file names, sorted.
        jobs: ids of the jobs that ran on it, ascending.
        versions: ids of the versions made from it (its own, and its jobs' results), ascending.
    """

    id: int
    created_at: datetime.datetime
    notes: str
    files: tuple[str, ...]
    jobs: tuple[int, ...]
    versions: tuple[int, ...]


def count_datasets(session: Session) -> int:
    """How many datasets the store holds."""
    return session.scalar(select(func.count()).select_from(Dataset)) or 0


def list_datasets(session: Session, *, limit: int = 50, offset: int = 0) -> list[DatasetRow]:
    """Datasets, newest first (by id), ``limit`` of them after skipping ``offset``.

    Raises:
        StoreError: a limit below 1 or a negative offset.
    """
    if limit < 1 or offset < 0:
        raise StoreError(f"limit must be 1 or more and offset 0 or more, got {limit}, {offset}")
    query = (
        select(Dataset)
        .options(selectinload(Dataset.entries))
        .order_by(Dataset.id.desc())
        .limit(limit)
        .offset(offset)
    )
    return _rows(session, list(session.scalars(query)))


def get_dataset(session: Session, dataset_id: int) -> DatasetRow:
    """One dataset and what it served.

    Raises:
        StoreError: no such dataset.
    """
    dataset = session.get(Dataset, dataset_id)
    if dataset is None:
        raise StoreError(f"no dataset {dataset_id}")
    return _rows(session, [dataset])[0]


def job_datasets(inputs: Any) -> set[int]:
    """The dataset ids a job's stored inputs name (``dataset``, ``positions[i].dataset``)."""
    if not isinstance(inputs, dict):
        return set()
    found = {inputs.get("dataset")}
    positions = inputs.get("positions")
    if isinstance(positions, list):
        found |= {p.get("dataset") for p in positions if isinstance(p, dict)}
    return {d for d in found if isinstance(d, int) and not isinstance(d, bool)}


def _rows(session: Session, datasets: Iterable[Dataset]) -> list[DatasetRow]:
    datasets = list(datasets)
    ids = {d.id for d in datasets}
    jobs: dict[int, set[int]] = {i: set() for i in ids}
    made: dict[int, set[int]] = {i: set() for i in ids}
    if ids:
        own = select(Version.id, Version.dataset_id).where(Version.dataset_id.in_(ids))
        for version_id, dataset_id in session.execute(own):
            if dataset_id is not None:
                made[dataset_id].add(version_id)
        for job_id, inputs, version_id in session.execute(
            select(Job.id, Job.inputs, Job.result_version_id)
        ):
            for dataset_id in job_datasets(inputs) & ids:
                jobs[dataset_id].add(job_id)
                if version_id is not None:
                    made[dataset_id].add(version_id)
    return [
        DatasetRow(
            id=d.id,
            created_at=d.created_at,
            notes=d.notes,
            files=tuple(entry.name for entry in d.entries),
            jobs=tuple(sorted(jobs[d.id])),
            versions=tuple(sorted(made[d.id])),
        )
        for d in datasets
    ]
