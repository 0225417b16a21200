"""Restore checks the whole backup before it writes anything, and a failure leaves the target as
it was: no store created, or the old store untouched (with --force too)."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import pytest

from calib_store import blobs, versions
from calib_store.backup import backup, check_backup, integrity, restore
from calib_store.db import DB_FILE, Store, StoreError, open_store
from tests.calib_store.store_docs import stereo_doc


def _fill(store: Store, rig: str = "tank") -> None:
    with store.transaction() as session:
        dataset = blobs.put_dataset(session, store.blobs_dir, {"l.png": b"left", "r.png": b"right"})
        versions.save_version(
            session, rig, "stereo", "air", stereo_doc(), dataset=dataset, created_by="ann"
        )


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(folder)): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and not p.name.endswith(("-wal", "-shm"))
    }


@pytest.fixture
def bk(store: Store, tmp_path: Path) -> Path:
    _fill(store)
    backup(store, tmp_path / "bk")
    return tmp_path / "bk"


def _damage(bk: Path, how: str) -> None:
    blob = next(blobs.blob_files(bk / "blobs"))
    if how == "missing blob":
        blob.unlink()
    elif how == "altered blob":
        blob.write_bytes(b"edited")
    elif how == "no manifest":
        (bk / "backup.json").unlink()
    elif how == "unknown revision":
        with sqlite3.connect(bk / DB_FILE) as connection:
            connection.execute("UPDATE alembic_version SET version_num = '9999_future'")
        connection.close()


DAMAGE = {
    "missing blob": "is missing",
    "altered blob": "does not match its content",
    "no manifest": "not a complete backup",
    "unknown revision": "does not know",
}


@pytest.mark.parametrize("how", list(DAMAGE))
def test_a_damaged_backup_creates_no_store(bk: Path, tmp_path: Path, how: str) -> None:
    _damage(bk, how)
    with pytest.raises(StoreError, match=DAMAGE[how]):
        restore(tmp_path / "new", bk)
    assert not (tmp_path / "new").exists()
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".new")) == []
    with pytest.raises(StoreError, match=DAMAGE[how]):
        check_backup(bk)


@pytest.mark.parametrize("how", list(DAMAGE))
def test_a_damaged_backup_leaves_the_old_store_even_with_force(
    bk: Path, tmp_path: Path, how: str
) -> None:
    old = open_store(tmp_path / "old")
    _fill(old, rig="boat")
    old.close()
    before = _snapshot(tmp_path / "old")
    _damage(bk, how)
    with pytest.raises(StoreError, match=DAMAGE[how]):
        restore(tmp_path / "old", bk, force=True)
    assert _snapshot(tmp_path / "old") == before
    assert [p.name for p in (tmp_path / "old").iterdir() if p.name.startswith(".")] == []


def test_after_a_refused_restore_the_real_one_works(bk: Path, tmp_path: Path) -> None:
    blob = next(blobs.blob_files(bk / "blobs"))
    good = blob.read_bytes()
    blob.write_bytes(b"edited")
    with pytest.raises(StoreError):
        restore(tmp_path / "new", bk)
    blob.write_bytes(good)
    report = restore(tmp_path / "new", bk)
    assert (report.versions, report.blobs) == (1, 2)
    restored = open_store(tmp_path / "new")
    assert integrity(restored).ok
    restored.close()


def test_force_replaces_the_old_store_whole(bk: Path, tmp_path: Path) -> None:
    old = open_store(tmp_path / "old")
    _fill(old, rig="boat")
    with old.transaction() as session:
        blobs.put_dataset(session, old.blobs_dir, {"x": b"only in the old store"})
    old.close()
    (tmp_path / "old" / "notes.txt").write_text("the lab's own file")
    restore(tmp_path / "old", bk, force=True)
    store = open_store(tmp_path / "old")
    with store.sessions() as session:
        assert [v.rig.name for v in versions.list_versions(session)] == ["tank"]
    assert integrity(store).ok
    assert len(list(blobs.blob_files(store.blobs_dir))) == 2  # the old store's blob went too
    store.close()
    assert (tmp_path / "old" / "notes.txt").read_text() == "the lab's own file"
    assert [p.name for p in (tmp_path / "old").iterdir() if p.name.startswith(".")] == []


def test_a_path_that_does_not_exist_or_is_not_a_backup(tmp_path: Path) -> None:
    with pytest.raises(StoreError, match="no such folder"):
        restore(tmp_path / "new", tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(StoreError, match="not a vergecal store backup"):
        restore(tmp_path / "new", tmp_path / "empty")
    (tmp_path / "empty" / "backup.json").write_text(json.dumps({"format": 1}))
    with pytest.raises(StoreError, match=r"no vergecal\.db"):
        restore(tmp_path / "new", tmp_path / "empty")
    assert not (tmp_path / "new").exists()


def test_restore_to_a_sqlite_url_outside_the_data_dir(bk: Path, tmp_path: Path) -> None:
    (tmp_path / "dbs").mkdir()
    url = f"sqlite:///{tmp_path / 'dbs' / 'lab.db'}"
    old = open_store(tmp_path / "data", url=url)
    _fill(old, rig="boat")
    old.close()
    before = _snapshot(tmp_path / "dbs")
    blob = next(blobs.blob_files(bk / "blobs"))
    good = blob.read_bytes()
    blob.write_bytes(b"edited")
    with pytest.raises(StoreError, match="does not match"):
        restore(tmp_path / "data", bk, force=True, url=url)
    assert _snapshot(tmp_path / "dbs") == before
    blob.write_bytes(good)
    restore(tmp_path / "data", bk, force=True, url=url)
    store = open_store(tmp_path / "data", url=url)
    with store.sessions() as session:
        assert [v.rig.name for v in versions.list_versions(session)] == ["tank"]
    assert integrity(store).ok
    store.close()
    assert not (tmp_path / "data" / DB_FILE).exists()
