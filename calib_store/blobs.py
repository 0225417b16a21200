"""Content-addressed files and datasets.

A blob is a file named by the sha256 of its bytes, ``DATA_DIR/blobs/ab/cdef...`` (the first two
hex digits name the folder), written to a temporary file in the same folder, fsynced and renamed,
so a reader never sees half a file and the same content is stored once. The ``blobs`` table
lists the committed ones. A dataset is a manifest: file names mapped to blobs. The file is
written before its row commits, so a save that fails or is killed leaves at most an unreferenced
file (or a temporary one), which ``gc`` removes once it is older than its grace period. ``gc``
removes only blobs that no dataset lists, so deleting a version never deletes a blob another one
uses, and it never runs between a save's check of an existing file and that save's commit
(SQLite's write lock; on PostgreSQL a lock on the ``blobs`` table).
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy import exists, func, select, text
from sqlalchemy.orm import Session

from calib_store.db import BLOBS_DIR, StoreError
from calib_store.models import Blob, Dataset, DatasetBlob, Version

CHUNK = 1 << 20
"""Bytes read at a time when hashing or copying a file."""

GC_GRACE_S = 3600.0
"""``gc`` leaves files without a row alone while younger than this: a save may be in progress."""

TEMP_PREFIX = ".tmp-"
"""Name prefix of a blob being written (in its folder), renamed to the hash when complete."""

BlobSource = bytes | Path


def blob_path(blobs_dir: Path, sha256: str) -> Path:
    """Where the blob with this hash lives: ``blobs_dir/ab/cdef...``."""
    if len(sha256) != 64 or any(c not in "0123456789abcdef" for c in sha256):
        raise StoreError(f"not a sha256 hex digest: {sha256!r}")
    return blobs_dir / sha256[:2] / sha256[2:]


def sha256_of(source: BlobSource) -> str:
    """The sha256 hex digest of bytes or of a file's content (read in chunks)."""
    digest = hashlib.sha256()
    for chunk in _chunks(source):
        digest.update(chunk)
    return digest.hexdigest()


def put_blob(session: Session, blobs_dir: Path, source: BlobSource) -> str:
    """Store bytes or a file's content once; returns its sha256.

    Args:
        session: the caller's transaction (the ``blobs`` row is added there).
        blobs_dir: ``DATA_DIR/blobs``.
        source: the bytes, or the path of a file to copy.

    Raises:
        StoreError: the file cannot be read, or the blob cannot be written.
    """
    sha = sha256_of(source)
    path = blob_path(blobs_dir, sha)
    # The row before the file check: its insert takes SQLite's write lock, or waits for a
    # PostgreSQL gc holding the blobs table, so no gc removes the file between the check and
    # the commit (the row commits with the caller's transaction, after the file is written).
    if session.get(Blob, sha) is None:
        session.add(Blob(sha256=sha, size=_size(source)))
        session.flush()
    if not path.is_file() or sha256_of(path) != sha:
        write_blob_file(path, source, sha)
    return sha


def read_blob(blobs_dir: Path, sha256: str) -> bytes:
    """The bytes of a blob.

    Raises:
        StoreError: no such blob on disk.
    """
    try:
        return blob_path(blobs_dir, sha256).read_bytes()
    except FileNotFoundError:
        raise StoreError(f"blob {sha256} is missing from {blobs_dir}") from None


def put_dataset(
    session: Session,
    blobs_dir: Path,
    files: Mapping[str, BlobSource] | Sequence[Path],
    *,
    notes: str = "",
) -> Dataset:
    """Store files as blobs and a dataset whose manifest names them.

    Args:
        session: the caller's transaction.
        blobs_dir: ``DATA_DIR/blobs``.
        files: name -> bytes or path; or paths, named by their file names.
        notes: free text.

    Returns:
        The dataset (``manifest(dataset)`` lists name -> sha256).

    Raises:
        StoreError: no files, two files with one name, or a file that cannot be read.
    """
    if isinstance(files, Mapping):
        named = dict(files)
    else:
        named = {}
        for path in files:
            if path.name in named:
                raise StoreError(f"two files of the dataset are named {path.name!r}")
            named[path.name] = path
    if not named:
        raise StoreError("a dataset needs at least one file")
    hashes = {name: put_blob(session, blobs_dir, source) for name, source in sorted(named.items())}
    dataset = Dataset(manifest_sha256=_manifest_hash(hashes), notes=notes)
    dataset.entries = [DatasetBlob(name=name, blob_sha256=sha) for name, sha in hashes.items()]
    session.add(dataset)
    session.flush()
    return dataset


def manifest(dataset: Dataset) -> dict[str, str]:
    """The dataset's files: name -> sha256, sorted by name."""
    return {entry.name: entry.blob_sha256 for entry in dataset.entries}


def references(session: Session, sha256: str) -> int:
    """How many dataset entries use this blob."""
    query = select(func.count()).select_from(DatasetBlob).where(DatasetBlob.blob_sha256 == sha256)
    return session.scalar(query) or 0


@dataclass(frozen=True)
class GcReport:
    """What ``gc`` removed.

    Attributes:
        blobs: hashes of the unreferenced blobs removed (row and file).
        orphan_files: files without a row removed (left by failed saves): a blob's hash,
            ``ab/.tmp-...`` for a temporary file whose write was killed before its rename, or
            the path (under ``blobs/``) of a file whose name is not a blob's.
        bytes_freed: total size removed.
        empty_folders: fan-out folders (``ab``) removed because they were left empty.
    """

    blobs: tuple[str, ...]
    orphan_files: tuple[str, ...]
    bytes_freed: int
    empty_folders: tuple[str, ...] = ()


def gc(session: Session, blobs_dir: Path, *, grace_s: float = GC_GRACE_S) -> GcReport:
    """Remove blobs that no dataset lists, and stray files older than ``grace_s`` seconds.

    Stray files are blob files without a row, the temporary files of killed writes and files
    whose names are not blobs'; the fan-out folders left empty go too.

    The rows go in the caller's transaction; the files are deleted after the rows are flushed
    (a file whose row rollback restores is re-created by the next ``put_blob`` of its bytes).
    """
    if session.get_bind().dialect.name == "postgresql":
        # Wait for the saves in progress to commit their rows (put_blob inserts its row before
        # it trusts a file already there), and keep new ones out until this one commits.
        session.execute(text("LOCK TABLE blobs IN SHARE ROW EXCLUSIVE MODE"))
    unreferenced = list(
        session.scalars(select(Blob).where(~exists().where(DatasetBlob.blob_sha256 == Blob.sha256)))
    )
    known = set(session.scalars(select(Blob.sha256)))
    removed: list[str] = []
    freed = 0
    for blob in unreferenced:
        session.delete(blob)
        removed.append(blob.sha256)
    session.flush()
    for sha in removed:
        freed += _unlink(blob_path(blobs_dir, sha))
    orphans: list[str] = []
    now = time.time()
    for path in blob_files(blobs_dir):
        name = path.parent.name + path.name
        if name in known or name in removed:
            continue
        if _age_s(path, now) >= grace_s:
            orphans.append(name)
            freed += _unlink(path)
    # a write killed before its rename, and files that are not blobs at all
    for path in [*temp_files(blobs_dir), *foreign_files(blobs_dir)]:
        if _age_s(path, now) >= grace_s:
            orphans.append(path.relative_to(blobs_dir).as_posix())
            freed += _unlink(path)
    folders = remove_empty_folders(blobs_dir)
    return GcReport(
        blobs=tuple(removed),
        orphan_files=tuple(orphans),
        bytes_freed=freed,
        empty_folders=tuple(folders),
    )


def check_blobs(session: Session, blobs_dir: Path) -> list[str]:
    """Problems with the blobs, one line each, naming the datasets and versions a bad blob serves.

    A listed blob missing or whose bytes do not match its name, a dataset entry whose blob has
    no row, and a file under ``blobs_dir`` whose name is not a blob's (``gc`` removes it).
    """
    problems = []
    for sha in session.scalars(select(Blob.sha256).order_by(Blob.sha256)):
        path = blob_path(blobs_dir, sha)
        if not path.is_file():
            problems.append(f"blob {sha} is missing{_users(session, sha)}")
        elif sha256_of(path) != sha:
            problems.append(f"blob {sha} does not match its content{_users(session, sha)}")
    missing = session.execute(
        select(DatasetBlob.dataset_id, DatasetBlob.name, DatasetBlob.blob_sha256).where(
            ~exists().where(Blob.sha256 == DatasetBlob.blob_sha256)
        )
    )
    problems += [
        f"dataset {d} lists {name!r} but its blob is not stored{_users(session, sha)}"
        for d, name, sha in missing
    ]
    problems += [
        f"{BLOBS_DIR}/{path.relative_to(blobs_dir).as_posix()} is not a blob "
        "(its name is not a sha256): `vergecal store gc` removes it"
        for path in foreign_files(blobs_dir)
    ]
    return problems


def _users(session: Session, sha256: str) -> str:
    """`` (dataset 2 'l.png': versions 3, 4)``: where a blob is used, for a problem's line."""
    rows = session.execute(
        select(DatasetBlob.dataset_id, DatasetBlob.name)
        .where(DatasetBlob.blob_sha256 == sha256)
        .order_by(DatasetBlob.dataset_id, DatasetBlob.name)
    ).all()
    if not rows:
        return " (no dataset uses it)"
    parts = []
    for dataset_id, name in rows:
        ids = session.scalars(
            select(Version.id).where(Version.dataset_id == dataset_id).order_by(Version.id)
        ).all()
        used = f": version{'s' if len(ids) > 1 else ''} {', '.join(map(str, ids))}" if ids else ""
        parts.append(f"dataset {dataset_id} {name!r}{used}")
    return f" ({'; '.join(parts)})"


def _manifest_hash(hashes: Mapping[str, str]) -> str:
    text = json.dumps(sorted(hashes.items()), separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _size(source: BlobSource) -> int:
    if isinstance(source, bytes | bytearray | memoryview):
        return len(source)
    try:
        return Path(source).stat().st_size
    except OSError as exc:
        raise StoreError(f"cannot read {source}: {exc.strerror or exc}") from None


def _chunks(source: BlobSource) -> Iterator[bytes]:
    if isinstance(source, bytes | bytearray | memoryview):
        yield bytes(source)
        return
    try:
        with open(source, "rb") as stream:
            while chunk := stream.read(CHUNK):
                yield chunk
    except OSError as exc:
        raise StoreError(f"cannot read {source}: {exc.strerror or exc}") from None


def write_blob_file(path: Path, source: BlobSource, sha: str) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=TEMP_PREFIX)
    except OSError as exc:
        raise StoreError(f"cannot write blob {sha}: {exc.strerror or exc}") from None
    try:
        digest = hashlib.sha256()
        with os.fdopen(fd, "wb") as stream:
            for chunk in _chunks(source):
                digest.update(chunk)
                stream.write(chunk)
            stream.flush()
            os.fsync(stream.fileno())
        if digest.hexdigest() != sha:
            what = "the bytes" if isinstance(source, bytes) else str(source)
            raise StoreError(f"{what} changed while it was being stored")
        os.replace(tmp, path)
        _fsync_dir(path.parent)
    except OSError as exc:
        raise StoreError(f"cannot write blob {sha}: {exc.strerror or exc}") from None
    finally:
        Path(tmp).unlink(missing_ok=True)


def _fsync_dir(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def blob_files(blobs_dir: Path) -> Iterator[Path]:
    """The files under ``blobs_dir`` named as blobs (``ab/cdef...``: a sha256 in two parts)."""
    if not blobs_dir.is_dir():
        return
    for folder in sorted(blobs_dir.iterdir()):
        if folder.is_dir() and _is_hex(folder.name, 2):
            for path in sorted(folder.iterdir()):
                if path.is_file() and _is_hex(path.name, 62):
                    yield path


def foreign_files(blobs_dir: Path) -> Iterator[Path]:
    """Files under ``blobs_dir`` (any depth) that are neither blobs nor blob writes' temporaries."""
    if not blobs_dir.is_dir():
        return
    for path in sorted(blobs_dir.rglob("*")):
        if path.is_dir():
            continue
        parts = path.relative_to(blobs_dir).parts
        in_fan_out = len(parts) == 2 and _is_hex(parts[0], 2)
        if in_fan_out and (_is_hex(parts[1], 62) or parts[1].startswith(TEMP_PREFIX)):
            continue
        yield path


def _is_hex(name: str, length: int) -> bool:
    return len(name) == length and all(c in "0123456789abcdef" for c in name)


def remove_empty_folders(blobs_dir: Path) -> list[str]:
    """Remove the empty folders under ``blobs_dir`` (deepest first); their relative paths."""
    removed: list[str] = []
    if not blobs_dir.is_dir():
        return removed
    for folder in sorted((p for p in blobs_dir.rglob("*") if p.is_dir()), reverse=True):
        try:
            folder.rmdir()
        except OSError:  # not empty (or a save has just written into it)
            continue
        removed.append(str(folder.relative_to(blobs_dir)))
    return removed


def temp_files(blobs_dir: Path) -> Iterator[Path]:
    """The temporary files of blob writes in progress (or killed before their rename)."""
    if blobs_dir.is_dir():
        yield from sorted(blobs_dir.glob(f"??/{TEMP_PREFIX}*"))


def _age_s(path: Path, now: float) -> float:
    """Seconds since ``path`` was last modified; 0 when it is gone (renamed or removed)."""
    try:
        return now - path.stat().st_mtime
    except FileNotFoundError:
        return 0.0


def _unlink(path: Path) -> int:
    try:
        size = path.stat().st_size
        path.unlink()
    except FileNotFoundError:
        return 0
    return size
