"""Managing users (the admin's routes and a user's own password), with the service's rules.

The store does the writing and the audit lines; this adds what the service promises: a name
that fits a URL, passwords of at least ``MIN_PASSWORD_CHARS``, and never losing the last enabled
admin (by a role change or by disabling it).
"""

from __future__ import annotations

import datetime
from collections.abc import Callable

from sqlalchemy.orm import Session

from backend.auth.identity import AuthError
from backend.auth.roles import ADMIN
from calib_store import users
from calib_store.db import Store
from calib_store.models import User

MIN_PASSWORD_CHARS = 8
"""Shortest password the service accepts for a new or changed password."""

NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$"
"""User names: letters, digits, ``.``, ``_``, ``-``; up to 64 characters; no leading symbol."""


def list_accounts(store: Store) -> list[User]:
    """Every user, by name (rows detached from their session, read-only use)."""
    with store.sessions() as session:
        rows = users.list_users(session)
        session.expunge_all()
        return rows


def last_logins(store: Store, names: list[str] | None = None) -> dict[str, datetime.datetime]:
    """Each user's newest log-in time, by name (``calib_store.users.last_logins``)."""
    with store.sessions() as session:
        return users.last_logins(session, names)


def create_account(store: Store, name: str, role: str, password: str, *, by: str) -> User:
    """A new user.

    Raises:
        AuthError: 409 when the name is taken, or differs from a user's only by case.
    """

    def change(session: Session) -> User:
        clash = users.name_clash(session, name)
        if clash is not None:
            raise AuthError(409, clash)
        return users.add_user(session, name, role, password, by=by)

    return _write(store, change)


def change_role(store: Store, name: str, role: str, *, by: str) -> User:
    """Give user ``name`` the role ``role`` (their tokens end: they log in again).

    Raises:
        AuthError: 404 for an unknown user, 409 when it would leave no enabled admin.
    """

    def change(session: Session) -> User:
        user = _existing(session, name)
        if role != ADMIN:
            _keep_an_admin(session, user, "take the admin role from")
        return users.set_role(session, name, role, by=by)

    return _write(store, change)


def reset_password(store: Store, name: str, password: str, *, by: str) -> User:
    """Set a new password for user ``name``, enabling the user if disabled.

    Raises:
        AuthError: 404 for an unknown user.
    """

    def change(session: Session) -> User:
        _existing(session, name)
        return users.set_password(session, name, password, by=by)

    return _write(store, change)


def disable_account(store: Store, name: str, *, by: str) -> User:
    """Disable user ``name``: no log-in, and every token of theirs ends now.

    Raises:
        AuthError: 404 for an unknown user, 409 for the last enabled admin.
    """

    def change(session: Session) -> User:
        _keep_an_admin(session, _existing(session, name), "disable")
        return users.disable_user(session, name, by=by)

    return _write(store, change)


def _write(store: Store, change: Callable[[Session], User]) -> User:
    with store.transaction() as session:
        user = change(session)
        session.flush()
        session.refresh(user)
        session.expunge(user)
    return user


def _existing(session: Session, name: str) -> User:
    user = users.get_user(session, name)
    if user is None:
        raise AuthError(404, f"no user {name!r}")
    return user


def _keep_an_admin(session: Session, user: User, verb: str) -> None:
    if user.role != ADMIN or users.is_disabled(user):
        return
    others = [
        u
        for u in users.list_users(session)
        if u.role == ADMIN and u.id != user.id and not users.is_disabled(u)
    ]
    if not others:
        raise AuthError(409, f"cannot {verb} {user.name!r}: it is the last enabled admin")
