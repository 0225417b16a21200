"""Online backup and restore of a SQLite store with its blobs; the integrity check."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from calib_store import blobs, versions
from calib_store.backup import backup, integrity, is_empty, restore
from calib_store.db import DB_FILE, Store, StoreError, open_store
from tests.calib_store.store_docs import stereo_doc


def _fill(store: Store) -> int:
    with store.transaction() as session:
        dataset = blobs.put_dataset(session, store.blobs_dir, {"l.png": b"left", "r.png": b"right"})
        version = versions.save_version(
            session, "tank", "stereo", "air", stereo_doc(), dataset=dataset, created_by="ann"
        )
        versions.activate(session, version, by="lab", approve=True)
        return version.id


def test_backup_then_restore_into_an_empty_store(store: Store, tmp_path: Path) -> None:
    vid = _fill(store)
    report = backup(store, tmp_path / "bk")
    assert (report.versions, report.blobs, report.blob_bytes) == (1, 2, 9)
    assert sorted(p.name for p in (tmp_path / "bk").iterdir()) == ["backup.json", "blobs", DB_FILE]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".bk")]
    restore(tmp_path / "other", tmp_path / "bk")
    other = open_store(tmp_path / "other")
    with other.sessions() as session:
        version = versions.get_version(session, vid)
        assert version.state == "active"
        assert version.parameters == stereo_doc()
        assert version.dataset is not None
        assert blobs.read_blob(other.blobs_dir, version.dataset.entries[0].blob_sha256) == b"left"
    assert integrity(other).ok
    other.close()


def test_backup_while_a_writer_holds_the_lock_is_consistent(store: Store, tmp_path: Path) -> None:
    _fill(store)
    with store.transaction() as session:
        versions.save_version(session, "tank", "stereo", "air", stereo_doc(), created_by="b")
        report = backup(store, tmp_path / "bk")  # not committed yet: not in the copy
    assert report.versions == 1


def test_backup_refuses_a_non_empty_target(store: Store, tmp_path: Path) -> None:
    (tmp_path / "bk").mkdir()
    (tmp_path / "bk" / "x").write_text("x")
    with pytest.raises(StoreError, match="not empty"):
        backup(store, tmp_path / "bk")


def test_restore_refuses_a_non_empty_store_unless_forced(store: Store, tmp_path: Path) -> None:
    _fill(store)
    backup(store, tmp_path / "bk")
    with store.transaction() as session:
        versions.save_version(session, "pool", "stereo", "water", stereo_doc(), created_by="b")
    with pytest.raises(StoreError, match="not empty"):
        restore(tmp_path, tmp_path / "bk")
    with store.sessions() as session:
        assert len(versions.list_versions(session)) == 2
    store.close()
    restore(tmp_path, tmp_path / "bk", force=True)
    reopened = open_store(tmp_path)
    with reopened.sessions() as session:
        assert [v.rig.name for v in versions.list_versions(session)] == ["tank"]
    assert not is_empty(reopened)
    reopened.close()


def test_restore_refuses_what_is_not_a_backup(tmp_path: Path) -> None:
    with pytest.raises(StoreError, match="not a vergecal store backup"):
        restore(tmp_path / "data", tmp_path)
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / DB_FILE).write_bytes(b"not a database at all" * 100)
    (tmp_path / "bad" / "backup.json").write_text("{}")
    with pytest.raises(StoreError, match="damaged"):
        restore(tmp_path / "data", tmp_path / "bad")


def test_restore_refuses_a_backup_with_a_missing_blob(store: Store, tmp_path: Path) -> None:
    _fill(store)
    backup(store, tmp_path / "bk")
    next(blobs.blob_files(tmp_path / "bk" / "blobs")).unlink()
    with pytest.raises(StoreError, match="missing"):
        restore(tmp_path / "other", tmp_path / "bk")
    assert not (tmp_path / "other").exists()


def test_integrity_reads_sqlite_s_own_check(store: Store, tmp_path: Path) -> None:
    _fill(store)
    assert integrity(store).ok
    with sqlite3.connect(store.sqlite_path or "") as connection:
        assert connection.execute("PRAGMA integrity_check").fetchone() == ("ok",)
