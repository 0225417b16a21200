"""Users with roles and scrypt password hashes (``hashlib.scrypt``, never a plain password).

A hash string is ``scrypt$N$r$p$SALT_HEX$KEY_HEX``: the cost parameters travel with the hash,
so they can be raised later without breaking old accounts. Verification is constant-time.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets

from sqlalchemy import select
from sqlalchemy.orm import Session

from calib_store import audit
from calib_store.db import StoreError
from calib_store.models import ROLES, User

SCRYPT_N = 2**14
SCRYPT_R = 8
SCRYPT_P = 1
KEY_BYTES = 32
SALT_BYTES = 16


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
        StoreError: unknown role, empty password or a name already taken.
    """
    if role not in ROLES:
        raise StoreError(f"role must be one of {', '.join(ROLES)}, got {role!r}")
    if not password:
        raise StoreError("a user needs a non-empty password")
    if session.scalar(select(User).where(User.name == name)) is not None:
        raise StoreError(f"user {name!r} exists already")
    user = User(name=name, role=role, password_hash=hash_password(password))
    session.add(user)
    session.flush()
    audit.record(session, who=by, action="user.add", after_id=user.id, details={"role": role})
    return user


def authenticate(session: Session, name: str, password: str) -> User | None:
    """The user when ``name`` and ``password`` match, else None."""
    user = session.scalar(select(User).where(User.name == name))
    if user is None or not verify_password(password, user.password_hash):
        return None
    return user
