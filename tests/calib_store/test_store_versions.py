"""Versions on a real SQLite file: immutability, lineage, states, activation, rollback, audit."""

from __future__ import annotations

import datetime

import pytest
from sqlalchemy import select

from calib_store import audit, versions
from calib_store.db import Store, StoreError
from calib_store.models import AuditEntry, User, Version
from calib_store.users import add_user, authenticate, hash_password, verify_password
from tests.calib_store.store_docs import reopen, stereo_doc


@pytest.fixture
def store(any_store: Store) -> Store:
    """Every test of this module on SQLite and on PostgreSQL."""
    return any_store


def _save(store: Store, *, rig: str = "tank", medium: str = "air", **doc: float) -> int:
    with store.transaction() as session:
        version = versions.save_version(
            session,
            rig,
            "stereo",
            medium,
            stereo_doc(medium=medium, **doc),
            {"rms_px": 0.2},
            created_by="ann",
            notes="test",
            code_version="0.1.0",
        )
        return version.id


def _states(store: Store) -> dict[int, str]:
    with store.sessions() as session:
        return {v.id: v.state for v in versions.list_versions(session)}


def test_save_returns_a_draft_with_the_contract_fields(store: Store) -> None:
    vid = _save(store)
    with store.sessions() as session:
        data = versions.version_dict(versions.get_version(session, vid), parameters=True)
    assert {"id", "rig", "kind", "medium", "state", "parent", "created_at"} <= set(data)
    assert (data["rig"], data["kind"], data["medium"], data["state"]) == (
        "tank",
        "stereo",
        "air",
        "draft",
    )
    assert data["parameters"]["T"] == [-0.29, 0.0, 0.0]
    created = datetime.datetime.fromisoformat(data["created_at"])
    assert created.utcoffset() == datetime.timedelta(0)


def test_a_saved_version_cannot_change(store: Store) -> None:
    vid = _save(store)
    with pytest.raises(StoreError, match="immutable"), store.transaction() as session:
        version = versions.get_version(session, vid)
        version.parameters = {"kind": "stereo"}
        session.flush()
    with pytest.raises(StoreError, match="immutable"), store.transaction() as session:
        versions.get_version(session, vid).notes = "rewritten"
    with store.sessions() as session:
        version = versions.get_version(session, vid)
        assert version.notes == "test"
        assert version.parameters["baseline_m"] == 0.29


def test_the_caller_s_parameters_are_copied(store: Store) -> None:
    doc = stereo_doc()
    with store.transaction() as session:
        vid = versions.save_version(session, "tank", "stereo", "air", doc, created_by="ann").id
    doc["T"][0] = 5.0
    with store.sessions() as session:
        assert versions.get_version(session, vid).parameters["T"][0] == -0.29


def test_derive_makes_a_child_and_lineage_walks_to_the_root(store: Store) -> None:
    root = _save(store)
    with store.transaction() as session:
        child = versions.derive(session, root, created_by="bob", notes="refit k1")
        grandchild = versions.derive(
            session, child, created_by="bob", parameters=stereo_doc(k1=-0.1)
        )
        ids = (child.id, grandchild.id)
    with store.sessions() as session:
        chain = versions.lineage(session, ids[1])
        assert [v.id for v in chain] == [ids[1], ids[0], root]
        assert chain[1].notes == "refit k1"
        assert chain[0].parameters["left"]["dist"][0] == -0.1
        assert chain[1].parameters["left"]["dist"][0] == -0.12
    with pytest.raises(StoreError, match="cannot change kind"), store.transaction() as session:
        versions.derive(session, root, created_by="bob", kind="intrinsics")


def test_bad_input_is_refused(store: Store) -> None:
    with store.transaction() as session:
        with pytest.raises(StoreError, match="kind"):
            versions.save_version(session, "tank", "mono", "air", {}, created_by="a")
        with pytest.raises(StoreError, match="medium"):
            versions.save_version(session, "tank", "stereo", "oil", {}, created_by="a")
        with pytest.raises(StoreError, match="plain JSON"):
            versions.save_version(
                session, "tank", "stereo", "air", {"x": float("nan")}, created_by="a"
            )
        with pytest.raises(StoreError, match="no calibration version 42"):
            versions.get_version(session, 42)


def test_activate_needs_approval_then_retires_the_previous_one(store: Store) -> None:
    a, b = _save(store), _save(store, baseline_m=0.3)
    with pytest.raises(StoreError, match="draft"), store.transaction() as session:
        versions.activate(session, a, by="lab")
    with store.transaction() as session:
        versions.approve(session, a, by="lab")
        first = versions.activate(session, a, by="lab")
        assert first.previous_id is None
    with store.transaction() as session:
        second = versions.activate(session, b, by="lab", approve=True)
        assert (second.previous_id, second.by, second.action) == (a, "lab", "activate")
    assert _states(store) == {a: "retired", b: "active"}
    with store.sessions() as session:
        active = versions.active_version(session, "tank", "stereo", "air")
        assert active is not None and active.id == b


def test_one_active_per_rig_kind_and_medium(store: Store) -> None:
    air, water, other_rig = _save(store), _save(store, medium="water"), _save(store, rig="pool")
    with store.transaction() as session:
        for vid in (air, water, other_rig):
            versions.activate(session, vid, by="lab", approve=True)
    assert set(_states(store).values()) == {"active"}


def test_rollback_walks_back_and_stops_at_the_first(store: Store) -> None:
    a, b, c = (_save(store, fx=1600.0 + i) for i in range(3))
    with store.transaction() as session:
        for vid in (a, b, c):
            versions.activate(session, vid, by="lab", approve=True)
    with store.transaction() as session:
        back = versions.rollback(session, "tank", "stereo", "air", by="lab")
        assert (back.version_id, back.previous_id, back.action) == (b, c, "rollback")
    with store.transaction() as session:
        assert versions.rollback(session, "tank", "stereo", "air", by="lab").version_id == a
    assert _states(store) == {a: "active", b: "retired", c: "retired"}
    with pytest.raises(StoreError, match="nothing to roll back"), store.transaction() as session:
        versions.rollback(session, "tank", "stereo", "air", by="lab")
    with store.sessions() as session:
        actions = [
            (h.action, h.version_id) for h in versions.history(session, "tank", "stereo", "air")
        ]
    assert actions == [
        ("activate", a),
        ("activate", b),
        ("activate", c),
        ("rollback", b),
        ("rollback", a),
    ]


def test_retire_and_reactivate(store: Store) -> None:
    a = _save(store)
    with store.transaction() as session:
        versions.activate(session, a, by="lab", approve=True)
        versions.retire(session, a, by="lab")
    with store.sessions() as session:
        assert versions.active_version(session, "tank", "stereo", "air") is None
    with pytest.raises(StoreError, match="retired already"), store.transaction() as session:
        versions.retire(session, a, by="lab")
    with pytest.raises(StoreError, match="no active"), store.transaction() as session:
        versions.rollback(session, "tank", "stereo", "air", by="lab")
    with store.transaction() as session:
        versions.activate(session, a, by="lab")
    with pytest.raises(StoreError, match="active already"), store.transaction() as session:
        versions.activate(session, a, by="lab")
    with pytest.raises(StoreError, match="only a draft"), store.transaction() as session:
        versions.approve(session, a, by="lab")


def test_every_state_change_is_audited_in_its_transaction(store: Store) -> None:
    a, b = _save(store), _save(store)
    with store.transaction() as session:
        versions.activate(session, a, by="lab", approve=True)
    with pytest.raises(RuntimeError), store.transaction() as session:
        versions.activate(session, b, by="eve", approve=True)
        raise RuntimeError("crash before commit")
    assert _states(store) == {a: "active", b: "draft"}
    with store.sessions() as session:
        lines = audit.entries(session, action_prefix="version.")
        assert all(line.who != "eve" for line in lines)
        actions = [line.action for line in reversed(lines)]
    assert actions == ["version.save", "version.save", "version.approve", "version.activate"]


def test_list_versions_filters(store: Store) -> None:
    a, _, c = _save(store), _save(store, medium="water"), _save(store, rig="pool")
    with store.transaction() as session:
        versions.activate(session, c, by="lab", approve=True)
    with store.sessions() as session:
        assert [v.id for v in versions.list_versions(session, rig="tank", medium="air")] == [a]
        assert [v.id for v in versions.list_versions(session, state="active")] == [c]
        with pytest.raises(StoreError, match="no rig named"):
            versions.list_versions(session, rig="nowhere")


def test_delete_draft_keeps_parents(store: Store) -> None:
    a = _save(store)
    with store.transaction() as session:
        child = versions.derive(session, a, created_by="ann").id
    with pytest.raises(StoreError, match="derived"), store.transaction() as session:
        versions.delete_draft(session, a, by="ann")
    with store.transaction() as session:
        versions.delete_draft(session, child, by="ann")
    assert list(_states(store)) == [a]


def test_passwords_are_scrypt_hashes_never_plain(store: Store) -> None:
    hashed = hash_password("s3cret")
    assert hashed.startswith("scrypt$16384$8$1$") and "s3cret" not in hashed
    assert hash_password("s3cret") != hashed  # a salt per hash
    assert verify_password("s3cret", hashed)
    assert not verify_password("S3cret", hashed)
    assert not verify_password("s3cret", "garbage")
    with store.transaction() as session:
        add_user(session, "ann", "lab", "s3cret", by="admin")
        with pytest.raises(StoreError, match="exists"):
            add_user(session, "ann", "lab", "x", by="admin")
        with pytest.raises(StoreError, match="role"):
            add_user(session, "bob", "boss", "x", by="admin")
    with store.sessions() as session:
        assert authenticate(session, "ann", "s3cret") is not None
        assert authenticate(session, "ann", "wrong") is None
        user = session.scalar(select(User))
        assert user is not None and "s3cret" not in user.password_hash
        assert session.scalar(select(AuditEntry).where(AuditEntry.action == "user.add"))


def test_a_second_handle_sees_committed_versions_only(store: Store) -> None:
    other = reopen(store)
    with store.transaction() as session:
        versions.save_version(session, "tank", "stereo", "air", stereo_doc(), created_by="a")
        with other.sessions() as reader:
            assert reader.scalar(select(Version)) is None
    with other.sessions() as reader:
        assert reader.scalar(select(Version)) is not None
    other.close()
