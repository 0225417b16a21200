"""Blobs and datasets: content addressing, one copy per content, shared blobs survive deletes."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from sqlalchemy import func, select

from calib_store import blobs, versions
from calib_store.backup import integrity
from calib_store.db import Store, StoreError
from calib_store.models import Blob
from tests.calib_store.store_docs import stereo_doc


@pytest.fixture
def store(any_store: Store) -> Store:
    """Every test of this module on SQLite and on PostgreSQL."""
    return any_store


IMAGE = b"\x89PNG fake image bytes" * 100


def _files(store: Store) -> list[Path]:
    return list(blobs.blob_files(store.blobs_dir))


def test_a_blob_is_named_by_its_sha256_and_stored_once(store: Store) -> None:
    with store.transaction() as session:
        sha = blobs.put_blob(session, store.blobs_dir, IMAGE)
        assert blobs.put_blob(session, store.blobs_dir, IMAGE) == sha
    path = store.blobs_dir / sha[:2] / sha[2:]
    assert path.read_bytes() == IMAGE
    assert _files(store) == [path]
    assert blobs.read_blob(store.blobs_dir, sha) == IMAGE
    with store.sessions() as session:
        assert session.scalar(select(func.count()).select_from(Blob)) == 1
    assert not [p for p in path.parent.iterdir() if p.name.startswith(".")]  # no temp left


def test_a_file_is_streamed_in(store: Store, tmp_path: Path) -> None:
    image = tmp_path / "left01.png"
    image.write_bytes(IMAGE)
    with store.transaction() as session:
        assert blobs.put_blob(session, store.blobs_dir, image) == blobs.sha256_of(IMAGE)
    with pytest.raises(StoreError, match="cannot read"), store.transaction() as session:
        blobs.put_blob(session, store.blobs_dir, tmp_path / "missing.png")


def test_a_damaged_blob_file_is_rewritten_by_the_next_put(store: Store) -> None:
    with store.transaction() as session:
        sha = blobs.put_blob(session, store.blobs_dir, IMAGE)
    blobs.blob_path(store.blobs_dir, sha).write_bytes(b"bit rot")
    assert not integrity(store).ok
    with store.transaction() as session:
        blobs.put_blob(session, store.blobs_dir, IMAGE)
    assert integrity(store).ok


def test_datasets_share_blobs_and_list_a_manifest(store: Store, tmp_path: Path) -> None:
    (tmp_path / "left01.png").write_bytes(IMAGE)
    with store.transaction() as session:
        first = blobs.put_dataset(session, store.blobs_dir, [tmp_path / "left01.png"])
        second = blobs.put_dataset(
            session, store.blobs_dir, {"left01.png": IMAGE, "right01.png": b"right"}
        )
        assert blobs.manifest(first) == {"left01.png": blobs.sha256_of(IMAGE)}
        assert list(blobs.manifest(second)) == ["left01.png", "right01.png"]
        assert blobs.references(session, blobs.sha256_of(IMAGE)) == 2
        with pytest.raises(StoreError, match="at least one"):
            blobs.put_dataset(session, store.blobs_dir, {})
    assert len(_files(store)) == 2


def test_deleting_a_version_keeps_blobs_another_version_uses(store: Store) -> None:
    shared, own = IMAGE, b"only in the deleted version"
    with store.transaction() as session:
        kept = blobs.put_dataset(session, store.blobs_dir, {"a.png": shared})
        gone = blobs.put_dataset(session, store.blobs_dir, {"a.png": shared, "b.png": own})
        versions.save_version(
            session, "tank", "stereo", "air", stereo_doc(), dataset=kept, created_by="a"
        )
        doomed = versions.save_version(
            session, "tank", "stereo", "air", stereo_doc(), dataset=gone, created_by="a"
        ).id
    with store.transaction() as session:
        versions.delete_draft(session, doomed, by="a")
        report = blobs.gc(session, store.blobs_dir)
    assert report.blobs == (blobs.sha256_of(own),)
    assert report.bytes_freed == len(own)
    assert [p.read_bytes() for p in _files(store)] == [shared]
    assert integrity(store).ok


def test_gc_removes_stray_files_only_after_their_grace(store: Store) -> None:
    stray = b"written by a save that was killed"
    sha = blobs.sha256_of(stray)
    blobs.write_blob_file(blobs.blob_path(store.blobs_dir, sha), stray, sha)
    with store.transaction() as session:
        assert blobs.gc(session, store.blobs_dir).orphan_files == ()
    old = blobs.blob_path(store.blobs_dir, sha).stat().st_mtime - 2 * blobs.GC_GRACE_S
    os.utime(blobs.blob_path(store.blobs_dir, sha), (old, old))
    with store.transaction() as session:
        assert blobs.gc(session, store.blobs_dir).orphan_files == (sha,)
    assert _files(store) == []


def test_a_failed_transaction_stores_no_row(store: Store) -> None:
    with pytest.raises(RuntimeError), store.transaction() as session:
        blobs.put_dataset(session, store.blobs_dir, {"a.png": IMAGE})
        raise RuntimeError("killed")
    with store.sessions() as session:
        assert session.scalar(select(func.count()).select_from(Blob)) == 0
    assert integrity(store).ok  # the file left behind is a stray, not a broken row


def test_integrity_names_a_missing_blob(store: Store) -> None:
    with store.transaction() as session:
        sha = blobs.put_dataset(session, store.blobs_dir, {"a.png": IMAGE}).entries[0].blob_sha256
    blobs.blob_path(store.blobs_dir, sha).unlink()
    report = integrity(store)
    assert not report.ok and report.problems == (f"blob {sha} is missing (dataset 1 'a.png')",)
