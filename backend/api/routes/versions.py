"""Calibration versions for lab staff: list, show, lineage, diff, approve, activate, retire, roll
back, delete a draft, history, export, import, backup (the HTTP shell of
``backend.versions.operations``, as ``vergecal store`` is its command-line one).

Reads are open to every user; state changes, deletes and imports need ``lab`` (or admin), a
backup download needs ``admin``, and the user's name goes to the audit log. After an
activation, rollback or retirement the live pipeline (when it runs) re-reads its calibration
before the next pair. Store refusals are one line: 404 for an unknown version or rig, 409 for a
transition the store refuses, 422 for a file it cannot read (the documented 422 shape, naming
the ``file`` field: ``backend.api.errors.invalid``).
"""

from __future__ import annotations

import datetime
import io
import shutil
import tarfile
import tempfile
import zipfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path as FsPath
from pathlib import PurePosixPath
from typing import TYPE_CHECKING, Annotated, Any, Literal, TypeVar

from fastapi import APIRouter, File, Form, HTTPException, Path, Query, Request, UploadFile, status
from fastapi.responses import FileResponse, Response
from pydantic import BaseModel, Field
from starlette.background import BackgroundTask

from backend.api.deps import AdminUser, CurrentUser, LabUser, StoreDep
from backend.api.errors import invalid
from backend.api.params import MAX_ID
from backend.calibration.documents import check_export, read_document
from backend.versions import operations
from calib_store import versions
from calib_store.db import StoreError
from calib_store.formats import ros

if TYPE_CHECKING:
    from sqlalchemy.orm import Session

router = APIRouter(prefix="/api/versions", tags=["versions"])

VersionId = Annotated[int, Path(ge=1, le=MAX_ID)]
Kind = Literal["intrinsics", "stereo", "verged_model", "underwater", "distance_curve"]
Medium = Literal["air", "water"]
State = Literal["draft", "approved", "active", "retired"]
Method = Literal["chessboard", "scale", "maris", "refractive", "verged_prediction", "imported"]
Format = Literal["opencv", "ros", "kalibr", "json"]
RigName = Annotated[str, Query(min_length=1, max_length=200, pattern=r"^[^\x00]*$")]
TimeText = Annotated[
    str | None,
    Query(
        max_length=64,
        description="an ISO date (2026-12-01) or date-time (2026-12-01T14:00, UTC unless it "
        "gives its offset)",
    ),
]

IMPORT_MAX_BYTES = 4 * 1024 * 1024
"""Largest calibration file ``POST /import`` reads (a stereo YAML is a few kB)."""

EXPORT_FILES = {
    "opencv": ("yaml", "application/x-yaml"),
    "kalibr": ("yaml", "application/x-yaml"),
    "json": ("json", "application/json"),
    "ros": ("zip", "application/zip"),
}
"""Format -> (file extension, media type) of an export download."""

STEPS_LIMIT = 10000
"""Largest verge position (steps, either sign) an import takes, as the jobs' ``Steps``."""

T = TypeVar("T")


class Slot(BaseModel):
    """A rig, kind and medium: the slot that has at most one active version."""

    rig: str = Field(min_length=1, max_length=200, pattern=r"^[^\x00]*$")
    kind: Kind = "stereo"
    medium: Medium = "air"


class VersionPublic(BaseModel):
    """A version object (``vergecal store list --json``): no document, no metrics."""

    id: int
    rig: str
    kind: Kind
    medium: Medium
    method: Method | None = Field(description="how a stereo version was made; null otherwise")
    state: State
    parent: int | None
    created_at: str = Field(description="ISO date-time, UTC")
    created_by: str
    verge_steps: int | list[int] | None = Field(
        description="the stepper position S it holds for (steps, negative converges); a verged "
        "model: its positions; null: none recorded"
    )
    dataset: int | None
    code_version: str
    notes: str


class VersionRow(VersionPublic):
    """A row of the list: a version and the summary of its metrics."""

    metrics: dict[str, float] = Field(
        description="its top-level numeric metrics (rms_px, epipolar_rms_px, fit_residual_rms, "
        "...); GET /api/versions/{id} has them all"
    )


class ActivationPublic(BaseModel):
    """An activation record of a slot: who made which version active (or retired it), when,
    and which one was active before."""

    version: int
    action: Literal["activate", "rollback", "retire"]
    by: str
    at: str = Field(description="ISO date-time, UTC")
    previous: int | None


def _in_transaction(
    store: Any, work: Callable[[Session], T], *, field: tuple[str, str] = ("body", "file")
) -> T:
    """Run ``work`` in one store transaction; a ``StoreError`` or ``ValueError`` is a 4xx.

    Args:
        store: the calibration store.
        work: what to do in the transaction.
        field: (location, name) a ``ValueError``'s 422 names (the uploaded file, the format).
    """
    try:
        with store.transaction() as session:
            return work(session)
    except StoreError as exc:
        message = _first_line(exc)
        missing = message.startswith(("no calibration version", "no rig named"))
        code = status.HTTP_404_NOT_FOUND if missing else status.HTTP_409_CONFLICT
        raise HTTPException(code, message) from None
    except ValueError as exc:  # FormatError (a bad file, a format the kind cannot take)
        raise invalid(*field, _first_line(exc)) from None


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _reload_live(request: Request) -> None:
    """Tell the live pipeline (if it runs) to re-read the active calibration."""
    pipeline = getattr(request.app.state, "pipeline", None)
    if pipeline is not None:
        pipeline.reload()


@router.get("")
def list_versions(
    user: CurrentUser,
    store: StoreDep,
    rig: RigName | None = None,
    kind: Kind | None = None,
    medium: Medium | None = None,
    state: State | None = None,
    method: Method | None = None,
    since: TimeText = None,
    until: TimeText = None,
    limit: Annotated[int | None, Query(ge=1, le=100_000)] = None,
) -> list[VersionRow]:
    """Versions passing the filters, oldest first (``since``: created at or after it,
    ``until``: before it, a bare date up to the end of that day; ``limit``: the newest N),
    each with the summary of its metrics."""
    after, before = _time(since, "since"), _time(until, "until", end_of_day=True)
    rows = _in_transaction(
        store,
        lambda s: operations.list_rows(
            s,
            rig=rig,
            kind=kind,
            medium=medium,
            state=state,
            method=method,
            since=after,
            until=before,
            limit=limit,
            metrics=True,
        ),
    )
    return [VersionRow.model_validate(row) for row in rows]


def _time(text: str | None, name: str, *, end_of_day: bool = False) -> datetime.datetime | None:
    """A ``since``/``until`` query value as an aware time (422 naming the field if it is not)."""
    if text is None:
        return None
    try:
        return operations.parse_time(text, end_of_day=end_of_day)
    except ValueError as exc:
        raise invalid("query", name, str(exc)) from None


@router.get("/history")
def history(
    user: CurrentUser,
    store: StoreDep,
    rig: RigName,
    kind: Kind = "stereo",
    medium: Medium = "air",
) -> list[ActivationPublic]:
    """The activation records of a rig, kind and medium (activate, rollback, retire), oldest
    first."""
    rows = _in_transaction(store, lambda s: operations.history_rows(s, rig, kind, medium))
    return [ActivationPublic.model_validate(row) for row in rows]


@router.get(
    "/backup",
    response_class=FileResponse,
    responses={
        200: {"content": {"application/gzip": {}}, "description": "the backup as .tar.gz"},
        409: {"description": "a store on a database server (PostgreSQL): use its own tools"},
    },
)
def backup(user: AdminUser, store: StoreDep) -> FileResponse:
    """An online backup of the store (database and blobs) as a ``.tar.gz`` download, as
    ``vergecal store backup`` writes it (409 on PostgreSQL)."""
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y%m%dT%H%M%SZ")
    name = f"vergecal-backup-{stamp}"
    tmp = FsPath(tempfile.mkdtemp(prefix="vergecal-backup-"))
    try:
        report = operations.backup_to(store, tmp / name)
        archive = tmp / f"{name}.tar.gz"
        with tarfile.open(archive, "w:gz") as tar:
            tar.add(tmp / name, arcname=name)
    except StoreError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise HTTPException(status.HTTP_409_CONFLICT, _first_line(exc)) from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return FileResponse(
        archive,
        media_type="application/gzip",
        filename=archive.name,
        headers={
            "X-Backup-Versions": str(report["versions"]),
            "X-Backup-Blobs": str(report["blobs"]),
        },
        background=BackgroundTask(shutil.rmtree, tmp, ignore_errors=True),
    )


@router.post("/rollback")
def rollback(body: Slot, user: LabUser, store: StoreDep, request: Request) -> dict[str, Any]:
    """Re-activate the version active before the slot's current one (409: nothing before it)."""
    data = _in_transaction(
        store, lambda s: operations.rollback(s, body.rig, body.kind, body.medium, by=user.name)
    )
    _reload_live(request)
    return data


@router.post("/import", status_code=status.HTTP_201_CREATED)
def import_version(
    user: LabUser,
    store: StoreDep,
    file: Annotated[
        UploadFile,
        File(
            description="a calibration file: stereo in opencv/kalibr YAML or JSON, a verged "
            "model or distance curve JSON, or the zip of a ros export (left.yaml, right.yaml)"
        ),
    ],
    rig: Annotated[str | None, Form(min_length=1, max_length=200, pattern=r"^[^\x00]*$")] = None,
    medium: Annotated[Medium | None, Form()] = None,
    parent: Annotated[int | None, Form(ge=1, le=MAX_ID)] = None,
    format: Annotated[Format | None, Form()] = None,
    verge_steps: Annotated[
        int | None,
        Form(
            ge=-STEPS_LIMIT,
            le=STEPS_LIMIT,
            description="the verge position S (steps) the calibration holds for, when the file "
            "does not say (opencv, ros, kalibr never do; a json export does)",
        ),
    ] = None,
    notes: Annotated[str, Form(max_length=4000, pattern=r"^[^\x00]*$")] = "",
) -> dict[str, Any]:
    """Validate a calibration file and store it as a draft (422 a bad file, nothing stored)."""
    from backend.provenance import code_version

    name = PurePosixPath(file.filename or "upload").name or "upload"
    data = file.file.read(IMPORT_MAX_BYTES + 1)
    if len(data) > IMPORT_MAX_BYTES:
        raise HTTPException(
            status.HTTP_413_CONTENT_TOO_LARGE,
            f"{name}: larger than {IMPORT_MAX_BYTES} bytes (a calibration file is a few kB)",
        )
    with _uploaded(name, data) as (path, sources):
        try:
            doc = read_document(path, format, medium=medium, verge_steps=verge_steps)
        except ValueError as exc:
            message = _first_line(exc).replace(f"{path.parent}/", "")
            raise invalid("body", "file", message) from None
        return _in_transaction(
            store,
            lambda s: operations.import_document(
                s,
                store.blobs_dir,
                doc,
                sources,
                source_name=name,
                by=user.name,
                code_version=code_version(),
                rig=rig,
                parent_id=parent,
                notes=notes,
            ),
        )


@contextmanager
def _uploaded(name: str, data: bytes) -> Iterator[tuple[FsPath, list[FsPath]]]:
    """The upload as a file in a temporary folder (a zip: its ros files in a folder).

    Yields:
        The path to read and the files to keep as the version's dataset.
    """
    with tempfile.TemporaryDirectory(prefix="vergecal-import-") as tmp:
        folder = FsPath(tmp)
        if zipfile.is_zipfile(io.BytesIO(data)):
            base = folder / PurePosixPath(name).stem
            base.mkdir()
            _unzip_ros(name, data, base)
            yield base, [base / n for n in ros.FILES.values()]
            return
        path = folder / name
        path.write_bytes(data)
        yield path, [path]


def _unzip_ros(name: str, data: bytes, base: FsPath) -> None:
    """Write the two camera files of a ros export zip into ``base`` (422 if they are missing)."""
    wanted = set(ros.FILES.values())
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        members = {PurePosixPath(i.filename).name: i for i in archive.infolist() if not i.is_dir()}
        missing = sorted(wanted - members.keys())
        if missing:
            raise invalid(
                "body",
                "file",
                f"{name}: a zip must hold a ros export ({' and '.join(sorted(wanted))}); "
                f"missing {', '.join(missing)}",
            )
        for member in wanted:
            info = members[member]
            if info.file_size > IMPORT_MAX_BYTES:
                raise HTTPException(
                    status.HTTP_413_CONTENT_TOO_LARGE, f"{name}: {member} is too large"
                )
            (base / member).write_bytes(archive.read(info))


@router.get("/{version_id}")
def show(version_id: VersionId, user: CurrentUser, store: StoreDep) -> dict[str, Any]:
    """One version with its parameters, metrics and lineage (404 unknown)."""
    return _in_transaction(store, lambda s: operations.show(s, version_id))


@router.get("/{version_id}/lineage")
def lineage(version_id: VersionId, user: CurrentUser, store: StoreDep) -> dict[str, Any]:
    """Where a version comes from (``ancestors``: itself, its parent, ...) and what was made
    from it (``descendants``, by id), as version objects (404 unknown)."""
    return _in_transaction(store, lambda s: operations.lineage(s, version_id))


@router.delete("/{version_id}")
def delete_draft(version_id: VersionId, user: LabUser, store: StoreDep) -> dict[str, Any]:
    """Delete a draft that nothing derives from, and its dataset if no other version uses it
    (409 anything else); answers ``{"deleted": version}``."""
    return _in_transaction(store, lambda s: operations.delete_draft(s, version_id, by=user.name))


@router.get("/{a}/diff/{b}")
def diff(a: VersionId, b: VersionId, user: CurrentUser, store: StoreDep) -> dict[str, Any]:
    """Range change, parameters and metrics from version ``a`` (the reference) to ``b``,
    with ``warnings`` first (media, rigs, verge positions, a refractive model)."""
    return _in_transaction(store, lambda s: operations.diff_pair(s, a, b))


@router.post("/{version_id}/approve")
def approve(version_id: VersionId, user: LabUser, store: StoreDep) -> dict[str, Any]:
    """Approve a draft (409 anything else)."""
    return _in_transaction(store, lambda s: operations.approve(s, version_id, by=user.name))


@router.post("/{version_id}/activate")
def activate(
    version_id: VersionId, user: LabUser, store: StoreDep, request: Request
) -> dict[str, Any]:
    """Make the version the active one of its slot (a draft is approved first); the previous
    active one retires, and the live pipeline picks the new one up."""
    data = _in_transaction(store, lambda s: operations.activate(s, version_id, by=user.name))
    _reload_live(request)
    return data


@router.post("/{version_id}/retire")
def retire(
    version_id: VersionId, user: LabUser, store: StoreDep, request: Request
) -> dict[str, Any]:
    """Retire a version (the active one leaves its slot with none)."""
    data = _in_transaction(store, lambda s: operations.retire(s, version_id, by=user.name))
    _reload_live(request)
    return data


@router.get("/{version_id}/export")
def export(
    version_id: VersionId, user: CurrentUser, store: StoreDep, format: Format = "json"
) -> Response:
    """The version's calibration as a file download (ros: a zip of ``left.yaml`` and
    ``right.yaml``); opencv, ros and kalibr hold stereo versions only (422 otherwise)."""
    extension, media_type = EXPORT_FILES[format]
    filename = f"version-{version_id}-{format}.{extension}"

    def work(session: Session) -> bytes:
        version = versions.get_version(session, version_id)
        check_export(version.kind, format)
        with tempfile.TemporaryDirectory(prefix="vergecal-export-") as tmp:
            out = FsPath(tmp) / ("ros" if format == "ros" else filename)
            try:
                operations.export_file(version, format, out)
            except ValueError as exc:  # the download's name, not the server's temporary path
                raise ValueError(str(exc).replace(str(out), filename)) from None
            if format != "ros":
                return out.read_bytes()
            buffer = io.BytesIO()
            with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
                for name in ros.FILES.values():
                    archive.write(out / name, arcname=name)
            return buffer.getvalue()

    content = _in_transaction(store, work, field=("query", "format"))
    return Response(
        content,
        media_type=media_type,
        headers={"Content-Disposition": f'attachment; filename="{filename}"'},
    )
