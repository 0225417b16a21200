"""Online backup, restore and the integrity check of a SQLite store.

A backup is a folder: ``vergecal.db`` (SQLite's online backup API, consistent while others
write), ``blobs/`` (the blobs that copy lists, each checked against its hash) and
``backup.json`` (what it holds). It is built in a hidden temporary folder beside the target and
renamed into place, so a failed backup leaves nothing. Restore refuses a store that holds
anything unless forced, copies the blobs in first (content-addressed: adding is harmless), then
copies the database in with the backup API (one transaction on the destination) and migrates
it to head.
"""

from __future__ import annotations

import contextlib
import datetime
import json
import os
import shutil
import sqlite3
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy import func, select
from sqlalchemy.engine import make_url

from calib_store import blobs
from calib_store.db import BLOBS_DIR, DB_FILE, Store, StoreError, open_store
from calib_store.formats.common import make_temp_folder, umask_mode
from calib_store.models import Blob, Dataset, Rig, User, Version

MANIFEST = "backup.json"

SERVER_TOOLS = "backup and restore work on the SQLite store; use the database server's own tools"
"""Why a store on a database server (PostgreSQL) is refused: pg_dump and its kin do it."""


@dataclass(frozen=True)
class BackupReport:
    """A backup written or restored: its folder, how many versions and blobs, blob bytes."""

    path: Path
    versions: int
    blobs: int
    blob_bytes: int


@dataclass(frozen=True)
class IntegrityReport:
    """The integrity check: ``ok`` when ``problems`` is empty; what was checked."""

    ok: bool
    problems: tuple[str, ...]
    versions: int
    blobs: int


def backup(store: Store, dest: str | Path) -> BackupReport:
    """Write a consistent copy of the store (database and blobs) to the new folder ``dest``.

    The parent of ``dest`` must exist (it is not created); files and folders get the umask's
    modes.

    Raises:
        StoreError: not a SQLite store, ``dest`` exists and is not empty, its parent is missing,
            or a write fails.
    """
    source = _sqlite_path(store)
    dest = Path(dest)
    if dest.exists() and (not dest.is_dir() or any(dest.iterdir())):
        raise StoreError(f"backup target {dest} exists and is not empty")
    if not dest.resolve().parent.is_dir():
        raise StoreError(f"cannot write the backup {dest}: no such folder {dest.resolve().parent}")
    try:
        tmp = make_temp_folder(dest.parent, prefix=f".{dest.name}.partial-")
    except OSError as exc:
        raise StoreError(f"cannot write the backup {dest}: {exc.strerror or exc}") from None
    try:
        with _connect(source) as src, _connect(tmp / DB_FILE) as dst:
            src.backup(dst)
        report = _copy_blobs(tmp / DB_FILE, store.blobs_dir, tmp / BLOBS_DIR, dest)
        (tmp / MANIFEST).write_text(
            json.dumps(
                {
                    "format": 1,
                    "created_at": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
                    "versions": report.versions,
                    "blobs": report.blobs,
                    "blob_bytes": report.blob_bytes,
                }
            )
            + "\n",
            encoding="utf-8",
        )
        _follow_umask(tmp)
        if dest.exists():
            dest.rmdir()
        os.replace(tmp, dest)
    except (OSError, sqlite3.Error) as exc:
        raise StoreError(f"cannot write the backup {dest}: {exc}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return report


def restore(
    data_dir: str | Path, src: str | Path, *, force: bool = False, url: str | None = None
) -> BackupReport:
    """Replace the store under ``data_dir`` by the backup folder ``src``.

    Args:
        data_dir: the store's data directory (created if missing).
        src: a folder written by ``backup``.
        force: overwrite a store that holds versions, rigs, users, datasets or blobs.
        url: the store's database URL when it is not ``DATA_DIR/vergecal.db`` (as given to
            ``open_store``); a database server's is refused before anything is touched.

    Raises:
        StoreError: not a backup, a damaged backup, a non-empty store without ``force``, or a
            store on a database server.
    """
    if url is not None and make_url(url).get_backend_name() != "sqlite":
        raise StoreError(SERVER_TOOLS)
    src = Path(src)
    db = src / DB_FILE
    if not db.is_file():
        raise StoreError(f"{src} is not a vergecal store backup (no {DB_FILE})")
    problems = _sqlite_problems(db)
    if problems:
        raise StoreError(f"backup {src} is damaged: {problems[0]}")
    store = open_store(data_dir, url=url)
    try:
        if not force and not is_empty(store):
            raise StoreError(
                f"the store in {data_dir} is not empty: restore with --force to replace it"
            )
        target = _sqlite_path(store)
        report = _copy_blobs(db, src / BLOBS_DIR, store.blobs_dir, src)
        store.engine.dispose()
        try:
            with _connect(db) as source, _connect(target) as dst:
                dst.execute("PRAGMA busy_timeout = 30000")
                source.backup(dst)
        except sqlite3.Error as exc:
            raise StoreError(f"cannot restore {src}: {exc}") from None
    finally:
        store.close()
    open_store(data_dir, url=url).close()  # an older backup is migrated to head
    return BackupReport(
        path=src, versions=report.versions, blobs=report.blobs, blob_bytes=report.blob_bytes
    )


def is_empty(store: Store) -> bool:
    """True when the store holds no rig, version, dataset, user or blob."""
    with store.sessions() as session:
        for model in (Rig, Version, Dataset, User, Blob):
            if session.scalar(select(func.count()).select_from(model)):
                return False
    return not any(blobs.blob_files(store.blobs_dir))


def integrity(store: Store) -> IntegrityReport:
    """Check the database (SQLite ``integrity_check`` and foreign keys) and every blob."""
    problems: list[str] = []
    path = store.sqlite_path
    if path is not None:
        problems += _sqlite_problems(path)
    with store.sessions() as session:
        problems += blobs.check_blobs(session, store.blobs_dir)
        versions = session.scalar(select(func.count()).select_from(Version)) or 0
        count = session.scalar(select(func.count()).select_from(Blob)) or 0
    return IntegrityReport(
        ok=not problems, problems=tuple(problems), versions=versions, blobs=count
    )


def _follow_umask(folder: Path) -> None:
    """Give the files (0o666) and folders (0o777) under ``folder`` the umask's modes.

    The blobs are written with ``mkstemp`` (0o600); a backup is read by whoever restores it.
    """
    file_mode, folder_mode = umask_mode(), umask_mode(folder=True)
    for root, folders, files in os.walk(folder):
        for name in folders:
            Path(root, name).chmod(folder_mode)
        for name in files:
            Path(root, name).chmod(file_mode)


def _sqlite_path(store: Store) -> Path:
    path = store.sqlite_path
    if path is None:
        raise StoreError(SERVER_TOOLS)
    return path


@contextlib.contextmanager
def _connect(path: Path) -> Iterator[sqlite3.Connection]:
    connection = sqlite3.connect(path)
    try:
        yield connection
    finally:
        connection.close()


def _sqlite_problems(path: Path) -> list[str]:
    try:
        with _connect(path) as connection:
            rows = [r[0] for r in connection.execute("PRAGMA integrity_check")]
            keys = connection.execute("PRAGMA foreign_key_check").fetchall()
    except sqlite3.Error as exc:
        return [f"{path.name}: {exc}"]
    problems = [] if rows == ["ok"] else [f"integrity_check: {r}" for r in rows]
    problems += [
        f"foreign key of {table} row {rowid} -> {parent}" for table, rowid, parent, _ in keys
    ]
    return problems


def _copy_blobs(db: Path, from_dir: Path, to_dir: Path, label: Path) -> BackupReport:
    """Copy (verified by hash) every blob the database ``db`` lists from ``from_dir``."""
    with _connect(db) as connection:
        hashes = [r[0] for r in connection.execute("SELECT sha256 FROM blobs ORDER BY sha256")]
        versions = connection.execute("SELECT count(*) FROM calibration_versions").fetchone()[0]
    total = 0
    for sha in hashes:
        source = blobs.blob_path(from_dir, sha)
        if not source.is_file():
            raise StoreError(f"blob {sha} is missing from {from_dir}")
        target = blobs.blob_path(to_dir, sha)
        if not (target.is_file() and blobs.sha256_of(target) == sha):
            if blobs.sha256_of(source) != sha:
                raise StoreError(f"blob {sha} in {from_dir} does not match its content")
            blobs.write_blob_file(target, source, sha)
        total += target.stat().st_size
    return BackupReport(path=label, versions=versions, blobs=len(hashes), blob_bytes=total)
