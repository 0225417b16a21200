"""Users with roles and scrypt password hashes (``hashlib.scrypt``, never a plain password).

A hash string is ``scrypt$N$r$p$SALT_HEX$KEY_HEX``: the cost parameters travel with the hash,
so they can be raised later without breaking old accounts. Verification is constant-time.

A disabled account keeps its row (the audit log names it) but its hash is replaced by
``disabled$RANDOM``, which matches no password; giving it a new password (``set_password``)
enables it again. Any change of the hash string (new password, disabling) is what the service's
tokens are bound to, so old tokens stop working at once.
"""

from __future__ import annotations

import datetime
import hashlib
import hmac
import secrets

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from calib_store import audit
from calib_store.db import StoreError
from calib_store.models import ROLES, AuditEntry, User

SCRYPT_N = 2**14
SCRYPT_R = 8
SCRYPT_P = 1
KEY_BYTES = 32
SALT_BYTES = 16
DISABLED = "disabled"
"""Scheme of the hash string of a disabled account (matches no password)."""

_DUMMY_HASH = "scrypt$16384$8$1$" + "00" * SALT_BYTES + "$" + "00" * KEY_BYTES
"""Verified against for an unknown or disabled name: it costs the time of a wrong password."""


def hash_password(password: str, *, n: int = SCRYPT_N, r: int = SCRYPT_R, p: int = SCRYPT_P) -> str:
    """An scrypt hash string of ``password`` with a fresh random salt."""
    salt = secrets.token_bytes(SALT_BYTES)
    key = _scrypt(password, salt, n, r, p)
    return f"scrypt${n}${r}${p}${salt.hex()}${key.hex()}"


def verify_password(password: str, hashed: str) -> bool:
    """True when ``password`` matches ``hashed`` (constant-time compare); False if malformed."""
    try:
        scheme, n, r, p, salt_hex, key_hex = hashed.split("$")
        if scheme != "scrypt":
            return False
        key = bytes.fromhex(key_hex)
        candidate = _scrypt(password, bytes.fromhex(salt_hex), int(n), int(r), int(p), len(key))
    except ValueError:
        return False
    return hmac.compare_digest(candidate, key)


def _scrypt(password: str, salt: bytes, n: int, r: int, p: int, size: int = KEY_BYTES) -> bytes:
    return hashlib.scrypt(
        password.encode("utf-8"), salt=salt, n=n, r=r, p=p, dklen=size, maxmem=256 * n * r * p
    )


def add_user(session: Session, name: str, role: str, password: str, *, by: str) -> User:
    """Create a user (audited).

    Raises:
        StoreError: unknown role, empty password or a name already taken, or one that differs
            from an existing name only by case ("OLGA" beside "olga" would be two people in the
            audit log who are one).
    """
    _check_role(role)
    _check_password(password)
    clash = name_clash(session, name)
    if clash is not None:
        raise StoreError(clash)
    user = User(name=name, role=role, password_hash=hash_password(password))
    session.add(user)
    session.flush()
    audit.record(session, who=by, action="user.add", after_id=user.id, details={"role": role})
    return user


def name_clash(session: Session, name: str) -> str | None:
    """Why ``name`` cannot be a new user's (taken, or a user's but for case), or None."""
    taken = session.scalar(select(User.name).where(func.lower(User.name) == name.lower()))
    if taken is None:
        return None
    if taken == name:
        return f"user {name!r} exists already"
    return f"user {name!r} differs from the existing user {taken!r} only by case: pick another name"


def authenticate(session: Session, name: str, password: str) -> User | None:
    """The user when ``name`` and ``password`` match and the user is enabled, else None.

    An unknown or disabled name costs one scrypt hash too, so timing does not tell names apart.
    """
    user = get_user(session, name)
    if user is None or is_disabled(user):
        verify_password(password, _DUMMY_HASH)
        return None
    if not verify_password(password, user.password_hash):
        return None
    return user


def get_user(session: Session, name: str) -> User | None:
    """The user called ``name``, or None."""
    return session.scalar(select(User).where(User.name == name))


def list_users(session: Session) -> list[User]:
    """Every user (enabled or not), by name."""
    return list(session.scalars(select(User).order_by(User.name)))


def last_logins(session: Session, names: list[str] | None = None) -> dict[str, datetime.datetime]:
    """The time of each user's newest successful log-in (``auth.login`` audit lines), by name.

    Args:
        session: a store session.
        names: only these users (None: every user with a log-in).

    Returns:
        Name -> UTC time; a user who never logged in is missing.
    """
    query = (
        select(AuditEntry.who, func.max(AuditEntry.at))
        .where(AuditEntry.action == "auth.login")
        .group_by(AuditEntry.who)
    )
    if names is not None:
        query = query.where(AuditEntry.who.in_(names))
    return {who: at for who, at in session.execute(query)}


def is_disabled(user: User) -> bool:
    """True when ``user`` was disabled (``disable_user``) and not given a new password since."""
    return user.password_hash.startswith(DISABLED + "$")


def set_role(session: Session, name: str, role: str, *, by: str) -> User:
    """Change the role of user ``name`` (audited).

    Raises:
        StoreError: unknown user or role.
    """
    _check_role(role)
    user = _existing(session, name)
    before = user.role
    user.role = role
    audit.record(
        session, who=by, action="user.role", after_id=user.id, details={"from": before, "to": role}
    )
    return user


def set_password(session: Session, name: str, password: str, *, by: str) -> User:
    """Give user ``name`` a new password (audited, never the password); enables a disabled user.

    Raises:
        StoreError: unknown user or empty password.
    """
    _check_password(password)
    user = _existing(session, name)
    was_disabled = is_disabled(user)
    user.password_hash = hash_password(password)
    details = {"enabled": True} if was_disabled else {}
    audit.record(session, who=by, action="user.password", after_id=user.id, details=details)
    return user


def disable_user(session: Session, name: str, *, by: str) -> User:
    """Disable user ``name``: no password matches any more (audited).

    Raises:
        StoreError: unknown user.
    """
    user = _existing(session, name)
    user.password_hash = f"{DISABLED}${secrets.token_hex(KEY_BYTES)}"
    audit.record(session, who=by, action="user.disable", after_id=user.id)
    return user


def _existing(session: Session, name: str) -> User:
    user = get_user(session, name)
    if user is None:
        raise StoreError(f"no user {name!r}")
    return user


def _check_role(role: str) -> None:
    if role not in ROLES:
        raise StoreError(f"role must be one of {', '.join(ROLES)}, got {role!r}")


def _check_password(password: str) -> None:
    if not password:
        raise StoreError("a user needs a non-empty password")
