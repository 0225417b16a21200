"""Users in the store: role, password, disabling, each audited (SQLite and PostgreSQL)."""

from __future__ import annotations

import pytest

from calib_store import audit
from calib_store.db import Store, StoreError
from calib_store.users import (
    add_user,
    authenticate,
    disable_user,
    get_user,
    is_disabled,
    list_users,
    set_password,
    set_role,
)


def test_role_password_and_disabling_are_audited_and_take_effect(any_store: Store) -> None:
    with any_store.transaction() as session:
        add_user(session, "bob", "operator", "bob-password", by="admin")
        add_user(session, "ann", "lab", "ann-password", by="admin")
    with any_store.transaction() as session:
        assert set_role(session, "bob", "support", by="admin").role == "support"
        old_hash = get_user(session, "bob").password_hash  # type: ignore[union-attr]
        set_password(session, "bob", "bob-new-password", by="bob")
        assert get_user(session, "bob").password_hash != old_hash  # type: ignore[union-attr]
    with any_store.transaction() as session:
        assert authenticate(session, "bob", "bob-password") is None
        assert authenticate(session, "bob", "bob-new-password") is not None
        disable_user(session, "bob", by="admin")
    with any_store.transaction() as session:
        bob = get_user(session, "bob")
        assert bob is not None and is_disabled(bob)
        assert authenticate(session, "bob", "bob-new-password") is None
        assert [u.name for u in list_users(session)] == ["ann", "bob"]
        set_password(session, "bob", "bob-back-again", by="admin")
        assert not is_disabled(bob)
        actions = [
            (e.who, e.action, e.details) for e in audit.entries(session, action_prefix="user.")
        ]
    assert actions[:4] == [
        ("admin", "user.password", {"enabled": True}),
        ("admin", "user.disable", {}),
        ("bob", "user.password", {}),
        ("admin", "user.role", {"from": "operator", "to": "support"}),
    ]


def test_unknown_users_roles_and_empty_passwords_are_refused(any_store: Store) -> None:
    with any_store.transaction() as session:
        add_user(session, "bob", "operator", "bob-password", by="admin")
        with pytest.raises(StoreError, match="exists already"):
            add_user(session, "bob", "lab", "bob-password", by="admin")
        with pytest.raises(StoreError, match="'Bob' differs from the existing user 'bob' only by"):
            add_user(session, "Bob", "lab", "bob-password", by="admin")
        with pytest.raises(StoreError, match="no user"):
            set_role(session, "nobody", "lab", by="admin")
        with pytest.raises(StoreError, match="role must be"):
            set_role(session, "bob", "boss", by="admin")
        with pytest.raises(StoreError, match="non-empty"):
            set_password(session, "bob", "", by="admin")
        with pytest.raises(StoreError, match="no user"):
            disable_user(session, "nobody", by="admin")
        assert authenticate(session, "nobody", "x") is None
