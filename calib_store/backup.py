"""Online backup, restore and the integrity check of a SQLite store.

A backup is a folder: ``vergecal.db`` (SQLite's online backup API, consistent while others
write), ``blobs/`` (the blobs that copy lists, each checked against its hash) and
``backup.json`` (what it holds). It is built in a hidden temporary folder beside the target and
renamed into place, so a failed backup leaves nothing. Restore checks the whole backup first
(``backup.json`` present, the database readable and at a known revision, every blob present with
its hash), builds the new store in a hidden temporary folder beside its place (database copied
with the backup API, blobs, migrated to head), and only then renames it into place; a store that
holds anything is replaced only when forced, and only once the new one is complete.
"""

from __future__ import annotations

import contextlib
import datetime
import errno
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
from calib_store.db import BLOBS_DIR, DB_FILE, MIGRATIONS, Store, StoreError, open_store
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

    The whole backup is checked first (``check_backup``), then the new store is built in a
    hidden temporary folder beside its place and migrated to head, and only then renamed into
    place (the old database and blobs, with ``force``, are moved aside and removed after). A
    failure at any step leaves ``data_dir`` as it was.

    Args:
        data_dir: the store's data directory (created if missing; its parent must exist).
        src: a folder written by ``backup``.
        force: overwrite a store that holds versions, rigs, users, datasets or blobs.
        url: the store's database URL when it is not ``DATA_DIR/vergecal.db`` (as given to
            ``open_store``); a database server's is refused before anything is touched.

    Raises:
        StoreError: not a backup, an incomplete or damaged backup, a non-empty store without
            ``force``, or a store on a database server.
    """
    if url is not None and make_url(url).get_backend_name() != "sqlite":
        raise StoreError(SERVER_TOOLS)
    src, data_dir = Path(src), Path(data_dir)
    report = check_backup(src)
    target_db = Path(make_url(url).database or "") if url is not None else data_dir / DB_FILE
    target_blobs = data_dir / BLOBS_DIR
    if not force and not _is_empty_at(target_db, target_blobs):
        raise StoreError(
            f"the store in {data_dir} is not empty: restore with --force to replace it"
        )
    if not data_dir.resolve().parent.is_dir():
        raise StoreError(f"cannot restore into {data_dir}: no such folder {data_dir.parent}")
    fresh = not data_dir.exists()
    stage = _make_stage(data_dir.parent if fresh else data_dir, f".{data_dir.name}.restore-")
    try:
        try:
            with _connect(src / DB_FILE) as source, _connect(stage / DB_FILE) as dst:
                source.backup(dst)
        except sqlite3.Error as exc:
            raise StoreError(f"cannot restore {src}: {exc}") from None
        _copy_blobs(src / DB_FILE, src / BLOBS_DIR, stage / BLOBS_DIR, src)
        open_store(stage).close()  # an older backup is migrated to head
        with _connect(stage / DB_FILE) as staged:  # no WAL file to carry along
            staged.execute("PRAGMA journal_mode = DELETE")
        _follow_umask(stage)
        if fresh and url is None:
            os.replace(stage, data_dir)
        else:
            data_dir.mkdir(exist_ok=True)
            _swap_in(stage, [(stage / DB_FILE, target_db), (stage / BLOBS_DIR, target_blobs)])
    except OSError as exc:
        raise StoreError(f"cannot restore {src} into {data_dir}: {exc.strerror or exc}") from None
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return report


def check_backup(src: str | Path) -> BackupReport:
    """Check a backup folder whole, writing nothing: what it holds, or why it cannot be restored.

    A backup is complete when ``backup.json`` (written last) is there; its database must pass
    SQLite's checks and be at a revision of this code's migrations, and every blob it lists
    must be present with the right sha256.

    Raises:
        StoreError: no such folder, not a backup, an incomplete or damaged backup (one line).
    """
    src = Path(src)
    if not src.is_dir():
        raise StoreError(f"no such folder {src}" if not src.exists() else f"{src} is not a folder")
    db = src / DB_FILE
    if not (src / MANIFEST).is_file():
        if not db.is_file():
            raise StoreError(f"{src} is not a vergecal store backup (no {MANIFEST}, no {DB_FILE})")
        raise StoreError(f"{src} is not a complete backup (no {MANIFEST}): make a new backup")
    try:
        json.loads((src / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise StoreError(f"backup {src} is damaged: {MANIFEST}: {exc}") from None
    if not db.is_file():
        raise StoreError(f"backup {src} is damaged: no {DB_FILE}")
    problems = _sqlite_problems(db)
    if problems:
        raise StoreError(f"backup {src} is damaged: {problems[0]}")
    revision = _revision(db)
    if revision not in _known_revisions():
        raise StoreError(
            f"backup {src} has database revision {revision!r}, which this vergecal does not know"
            " (a newer version's backup?)"
        )
    try:
        return _check_blob_copies(db, src / BLOBS_DIR, src)
    except sqlite3.Error as exc:
        raise StoreError(f"backup {src} is damaged: {exc}") from None


def _revision(db: Path) -> str | None:
    try:
        with _connect(db) as connection:
            row = connection.execute("SELECT version_num FROM alembic_version").fetchone()
    except sqlite3.Error:
        return None
    return None if row is None else str(row[0])


def _known_revisions() -> set[str]:
    from alembic.script import ScriptDirectory

    script = ScriptDirectory(str(MIGRATIONS))
    return {revision.revision for revision in script.walk_revisions()}


def _check_blob_copies(db: Path, from_dir: Path, label: Path) -> BackupReport:
    """Every blob ``db`` lists present in ``from_dir`` with its hash (nothing is written)."""
    hashes, versions = _listed_blobs(db)
    total = 0
    for sha in hashes:
        source = blobs.blob_path(from_dir, sha)
        if not source.is_file():
            raise StoreError(f"backup {label} is damaged: blob {sha} is missing")
        if blobs.sha256_of(source) != sha:
            raise StoreError(f"backup {label} is damaged: blob {sha} does not match its content")
        total += source.stat().st_size
    return BackupReport(path=label, versions=versions, blobs=len(hashes), blob_bytes=total)


def _listed_blobs(db: Path) -> tuple[list[str], int]:
    with _connect(db) as connection:
        hashes = [r[0] for r in connection.execute("SELECT sha256 FROM blobs ORDER BY sha256")]
        versions = connection.execute("SELECT count(*) FROM calibration_versions").fetchone()[0]
    return hashes, int(versions)


def _make_stage(parent: Path, prefix: str) -> Path:
    try:
        return make_temp_folder(parent, prefix=prefix)
    except OSError as exc:
        raise StoreError(f"cannot restore into {parent}: {exc.strerror or exc}") from None


SQLITE_SIDE_FILES = ("-wal", "-shm", "-journal")
"""Files SQLite keeps beside a database: they belong to it and move with it."""


def _swap_in(stage: Path, moves: list[tuple[Path, Path]]) -> None:
    """Move each staged path onto its target; the old targets go aside first, back on failure.

    The old database's WAL and shared-memory files go aside with it (a WAL left beside the new
    database would be replayed into it).
    """
    aside = stage / ".old"
    aside.mkdir()
    moved_aside: list[tuple[Path, Path]] = []
    placed: list[Path] = []
    try:
        for number, (_new, target) in enumerate(moves):
            olds = [target]
            if target.name.endswith(".db"):
                olds += [target.with_name(target.name + side) for side in SQLITE_SIDE_FILES]
            for k, old in enumerate(olds):
                if old.exists():
                    keep = aside / f"{number}-{k}"
                    os.replace(old, keep)
                    moved_aside.append((keep, old))
        for new, target in moves:
            _move(new, target)
            placed.append(target)
    except OSError:
        for target in placed:
            _remove(target)
        for keep, old in reversed(moved_aside):
            os.replace(keep, old)
        raise


def _move(path: Path, target: Path) -> None:
    """Rename ``path`` to ``target``; across file systems, copy beside ``target`` then rename."""
    try:
        os.replace(path, target)
    except OSError as exc:
        if exc.errno != errno.EXDEV:
            raise
        tmp = target.with_name(f".{target.name}.restore-tmp")
        if path.is_dir():
            shutil.copytree(path, tmp)
        else:
            shutil.copy2(path, tmp)
        os.replace(tmp, target)


def _remove(path: Path) -> None:
    if path.is_dir():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


def _is_empty_at(db: Path, blobs_dir: Path) -> bool:
    """True when the database file (read, never created) holds no rig, version, dataset, user
    or blob, and ``blobs_dir`` holds no blob file."""
    if any(blobs.blob_files(blobs_dir)):
        return False
    if not db.is_file():
        return True
    tables = ("rigs", "calibration_versions", "datasets", "users", "blobs")
    try:
        with contextlib.closing(sqlite3.connect(f"{db.resolve().as_uri()}?mode=ro", uri=True)) as c:
            present = {r[0] for r in c.execute("SELECT name FROM sqlite_master WHERE type='table'")}
            return not any(
                c.execute(f"SELECT count(*) FROM {t}").fetchone()[0] for t in tables if t in present
            )
    except sqlite3.Error:
        return False  # a database that cannot be read is not taken for an empty one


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
