"""Datasets: the stored pairs folders (uploads, finished capture sessions, the inputs jobs and
imports copied), newest first, with their pair counts and the versions made from them; one
dataset with its pair and file names."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, HTTPException, Path, Query, Response
from pydantic import BaseModel, Field

from backend.api.deps import CurrentUser, StoreDep
from backend.api.params import MAX_ID
from backend.jobs.inputs import named_pairs
from calib_store import datasets
from calib_store.datasets import DatasetRow
from calib_store.db import StoreError

router = APIRouter(prefix="/api/datasets", tags=["datasets"])

DatasetId = Annotated[int, Path(ge=1, le=MAX_ID)]


class DatasetPublic(BaseModel):
    """A dataset: where it comes from (``notes``), its size, what was made from it."""

    id: int
    created_at: str = Field(description="when it was stored, ISO 8601 UTC")
    notes: str = Field(
        description="where it comes from: 'capture session 3 by operator: 12 pairs at S=-2', "
        "'upload of spots.zip by operator', 'stereo job 7 ...: inputs', 'imported file(s) of ...'"
    )
    pair_count: int = Field(description="image pairs among its files (left/right matched)")
    file_count: int
    jobs: list[int] = Field(description="ids of the jobs that ran on it, ascending")
    versions: list[int] = Field(
        description="ids of the versions made from it (whose dataset it is, or saved by a job "
        "that ran on it), ascending"
    )


class DatasetDetail(DatasetPublic):
    """A dataset with its pair names (for a job's ``exclude_views``, ``background``,
    ``distances``) and its file names."""

    pairs: list[str]
    files: list[str]


def _public(row: DatasetRow, pairs: list[str]) -> dict[str, object]:
    return {
        "id": row.id,
        "created_at": row.created_at.isoformat().replace("+00:00", "Z"),
        "notes": row.notes,
        "pair_count": len(pairs),
        "file_count": len(row.files),
        "jobs": list(row.jobs),
        "versions": list(row.versions),
    }


def _pairs(row: DatasetRow) -> list[str]:
    return [name for name, _, _ in named_pairs(row.files)]


@router.get("")
def list_datasets(
    user: CurrentUser,
    store: StoreDep,
    response: Response,
    limit: Annotated[int, Query(ge=1, le=200)] = 50,
    offset: Annotated[int, Query(ge=0, le=MAX_ID)] = 0,
) -> list[DatasetPublic]:
    """The datasets, newest first (``limit`` after ``offset``); header ``X-Total-Count``: how
    many there are. The pair names are in ``GET /api/datasets/{id}``."""
    with store.sessions() as session:
        rows = datasets.list_datasets(session, limit=limit, offset=offset)
        response.headers["X-Total-Count"] = str(datasets.count_datasets(session))
    return [DatasetPublic.model_validate(_public(row, _pairs(row))) for row in rows]


@router.get("/{dataset_id}")
def get_dataset(dataset_id: DatasetId, user: CurrentUser, store: StoreDep) -> DatasetDetail:
    """One dataset with its pair and file names (404 if there is none)."""
    with store.sessions() as session:
        try:
            row = datasets.get_dataset(session, dataset_id)
        except StoreError as exc:
            raise HTTPException(404, str(exc)) from None
    pairs = _pairs(row)
    return DatasetDetail.model_validate(
        {**_public(row, pairs), "pairs": pairs, "files": list(row.files)}
    )
