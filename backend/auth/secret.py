"""The key that signs log-in tokens: from the settings, else a file kept in the data directory.

A generated key is written once to ``DATA_DIR/secret_key`` (mode 0600), so tokens survive a
restart. A configured key must not be an obvious placeholder.
"""

from __future__ import annotations

import logging
import os
import secrets
import stat
from pathlib import Path

log = logging.getLogger(__name__)

SECRET_FILE = "secret_key"
"""Name of the generated key's file under the data directory."""

MIN_SECRET_BYTES = 32
"""Shortest signing key accepted (UTF-8 bytes)."""

PLACEHOLDERS = frozenset({"changeme", "change-me", "change_me", "changethis", "secret", "password"})
"""Values that are certainly not a real key (compared case-insensitively)."""


class SecretError(ValueError):
    """The signing key is unusable; one line saying why and what to do."""


def check_secret(value: str) -> str:
    """``value`` when it is a usable signing key.

    Raises:
        SecretError: a placeholder, or shorter than ``MIN_SECRET_BYTES``.
    """
    if value.strip().lower() in PLACEHOLDERS:
        raise SecretError(
            "is a placeholder, not a key: set a random value, e.g. "
            "`python -c 'import secrets; print(secrets.token_hex(32))'`, or leave it unset"
        )
    if len(value.encode("utf-8")) < MIN_SECRET_BYTES:
        raise SecretError(f"is shorter than {MIN_SECRET_BYTES} bytes: use a longer random value")
    return value


def signing_key(configured: str | None, data_dir: Path) -> bytes:
    """The key that signs tokens.

    Args:
        configured: the key from the settings (``VERGECAL_SECRET_KEY``), already checked; None
            to use the key file under ``data_dir``.
        data_dir: the service's data directory; the key file is created there on first use.

    Raises:
        SecretError: the key file is unreadable, empty or too short.
    """
    if configured is not None:
        return check_secret(configured).encode("utf-8")
    return _key_file(Path(data_dir) / SECRET_FILE)


def _key_file(path: Path) -> bytes:
    """Read the key at ``path``, creating it first if missing (complete or not at all)."""
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(secrets.token_hex(MIN_SECRET_BYTES) + "\n")
            f.flush()
            os.fsync(f.fileno())
        try:
            os.link(tmp, path)  # atomic, and refuses to replace a key another process wrote
            log.info("generated the token signing key in %s", path)
        except FileExistsError:
            pass
        finally:
            tmp.unlink()
    return _read_key(path)


def _read_key(path: Path) -> bytes:
    mode = stat.S_IMODE(path.stat().st_mode)
    if mode & 0o077:
        log.warning("%s was readable by others (mode %o): set to 0600", path, mode)
        path.chmod(0o600)
    value = path.read_text(encoding="utf-8").strip()
    try:
        return check_secret(value).encode("utf-8")
    except SecretError as exc:
        raise SecretError(
            f"the key in {path} {exc}; delete the file to generate a new one"
        ) from exc
