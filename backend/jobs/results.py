"""How every job kind saves its result: dataset, draft version and the job's end in one transaction.

A worker killed before the commit leaves nothing behind; a job cancelled meanwhile makes
``jobs.finish_job`` raise, which rolls the whole transaction back (never a version from a
cancelled job). The dataset holds the files the result was computed from (pairs, masks, corner
caches, a manifest) under the names the kind gives them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from backend.calibration.documents import Document
from backend.provenance import code_version
from calib_store import blobs, jobs, versions
from calib_store.db import Store


@dataclass(frozen=True)
class JobResult:
    """A job's result, ready to be saved.

    Attributes:
        rig: the rig's name in the store.
        document: the validated calibration document (``document_from_dict``).
        notes: the version's notes ("stereo job 3 on dataset 7").
        files: dataset file name -> file on disk; empty for a result made from versions alone.
        metrics: figures added to the document's own metrics.
        verge_steps: the verge position(s) recorded; None: the document's.
        parent: the version it was derived from (an underwater refinement's air calibration).
    """

    rig: str
    document: Document
    notes: str
    files: dict[str, Path] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)
    verge_steps: Any = None
    parent: int | None = None


def folder_files(folder: Path, *, under: str = "") -> dict[str, Path]:
    """Every file below ``folder``, named by its path relative to it (after ``under``)."""
    return {under + str(p.relative_to(folder)): p for p in sorted(folder.rglob("*")) if p.is_file()}


def save_result(store: Store, job_id: int, result: JobResult, *, created_by: str) -> int:
    """Save ``result`` as a draft version and finish job ``job_id``, in one transaction.

    Returns:
        The new version's id.

    Raises:
        StoreError: the job was cancelled or failed meanwhile (nothing is kept).
    """
    doc = result.document
    with store.transaction() as session:
        dataset = None
        if result.files:
            dataset = blobs.put_dataset(
                session, store.blobs_dir, dict(result.files), notes=f"{result.notes}: inputs"
            )
        version = versions.save_version(
            session,
            result.rig,
            doc.kind,
            doc.medium,
            doc.parameters,
            {**doc.metrics, **result.metrics},
            parent=result.parent,
            dataset=dataset,
            created_by=created_by,
            notes=result.notes,
            code_version=code_version(),
            verge_steps=doc.verge_steps if result.verge_steps is None else result.verge_steps,
        )
        jobs.finish_job(session, job_id, version.id)
        return version.id
