"""What every job kind reads: its stored inputs, the versions and datasets they name, the pairs.

Each kind's inputs are a frozen dataclass stored with the job (``dataclasses.asdict``) and read
back in the worker (``inputs_from_dict``). The same checks run twice: at ``POST /api/jobs``,
before anything is queued (a ``JobInputError`` naming the request field becomes a 422, a
missing dataset a 404), and in the worker, where the store may have changed since.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from sqlalchemy.orm import Session

from calib_store import blobs
from calib_store.db import Store
from calib_store.models import Dataset, Version
from hw.cameras.pairs import match_names

Progress = Callable[[str, float], None]
"""``progress(stage, fraction)``: fraction 0-1 of the whole job."""

T = TypeVar("T")


@dataclass(frozen=True)
class JobContext:
    """What a job kind's ``compute`` works with, inside the worker.

    Attributes:
        store: the store (blobs).
        session: a read session (the input versions and datasets).
        job_id: the job.
        inputs: the kind's inputs dataclass.
        work: a temporary folder of the job's own, removed after it.
        progress: the job's progress.
    """

    store: Store
    session: Session
    job_id: int
    inputs: Any
    work: Path
    progress: Progress


class JobError(ValueError):
    """A job that cannot run on its inputs; one line for the operator."""


class JobInputError(JobError):
    """An input refused before the job is queued.

    Attributes:
        field: the request field it is about (``"air"``, ``"positions"``, ...).
        status: 422, or 404 for a dataset that does not exist.
    """

    def __init__(self, field: str, message: str, *, status: int = 422) -> None:
        super().__init__(message)
        self.field = field
        self.status = status


def inputs_from_dict(cls: type[T], kind: str, data: dict[str, Any]) -> T:
    """The inputs stored with a job of ``kind`` (``dataclasses.asdict`` of a ``cls``)."""
    try:
        return cls(**data)
    except TypeError as exc:
        raise JobError(f"bad {kind} job inputs: {exc}") from None


def input_dataset(session: Session, dataset_id: int, *, field: str = "dataset") -> Dataset:
    """The dataset ``dataset_id`` (a ``JobInputError`` with status 404 if there is none)."""
    dataset = session.get(Dataset, dataset_id)
    if dataset is None:
        raise JobInputError(field, f"no dataset {dataset_id}: upload the pairs first", status=404)
    return dataset


def dataset_pairs(dataset: Dataset) -> list[tuple[str, str, str]]:
    """(pair name, left file, right file) of each image pair of a dataset, by the names of its
    files alone (nothing read; the files are the dataset's names, ``blobs.manifest`` keys)."""
    return named_pairs(blobs.manifest(dataset))


def named_pairs(names: Iterable[str]) -> list[tuple[str, str, str]]:
    """(pair name, left file, right file) of each image pair among a dataset's file names."""
    return match_names(names).pairs


def pair_names(dataset: Dataset, *, field: str = "dataset", at_least: int = 1) -> list[str]:
    """The names of the image pairs in a dataset, from its file names alone (nothing read).

    Raises:
        JobInputError: fewer than ``at_least`` pairs.
    """
    names = [name for name, _, _ in dataset_pairs(dataset)]
    if len(names) < at_least:
        raise JobInputError(
            field,
            f"dataset {dataset.id} holds {len(names)} image pair(s), this job needs "
            f"{at_least} or more",
        )
    return names


def input_version(
    session: Session,
    version_id: int,
    *,
    field: str,
    kind: str,
    medium: str | None = None,
    what: str = "",
) -> Version:
    """The version ``version_id``, checked to be of ``kind`` (and ``medium``).

    Args:
        session: the store's session.
        version_id: the version's id.
        field: the request field that names it (for the 422).
        kind: the store kind it must have (``"stereo"``).
        medium: the medium it must have, or None for either.
        what: how the message calls it ("an in-air stereo calibration").

    Raises:
        JobInputError: no such version, or another kind or medium.
    """
    version = session.get(Version, version_id)
    what = what or f"a {kind} version"
    if version is None:
        raise JobInputError(field, f"no version {version_id}: {field} must be {what}")
    if version.kind != kind:
        raise JobInputError(
            field, f"version {version_id} is a {version.kind} version: {field} must be {what}"
        )
    if medium is not None and version.medium != medium:
        raise JobInputError(
            field,
            f"version {version_id} is a {version.medium} calibration: {field} must be {what}",
        )
    return version


def materialise(store: Store, dataset: Dataset, folder: Path) -> None:
    """Write the dataset's files into ``folder`` under their dataset names."""
    for name, sha in blobs.manifest(dataset).items():
        path = folder / name
        if folder.resolve() not in path.resolve().parents:
            raise JobError(f"dataset {dataset.id}: file name {name!r} leaves the folder")
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(blobs.read_blob(store.blobs_dir, sha))
