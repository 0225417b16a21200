"""The first admin: created on the first start of a store with no users, never again."""

from __future__ import annotations

import logging
import secrets

from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError

from backend.auth.roles import ADMIN
from calib_store.db import Store, StoreError
from calib_store.models import User
from calib_store.users import add_user

log = logging.getLogger(__name__)

FIRST_ADMIN = "admin"
"""Name of the first admin."""

GENERATED_PASSWORD_BYTES = 12
"""Random bytes of a generated first password (16 URL-safe characters)."""


def ensure_first_admin(store: Store, password: str | None = None) -> bool:
    """Create the user ``admin`` if the store has no user at all.

    The password is ``password`` (``VERGECAL_ADMIN_PASSWORD``) or a random one, logged once at
    WARNING level (it shows on the service's console whatever the log configuration) and never
    stored in clear.

    Args:
        store: the open store.
        password: the first admin's password; None to generate one.

    Returns:
        True when the admin was created now.
    """
    generated = password is None
    secret = secrets.token_urlsafe(GENERATED_PASSWORD_BYTES) if password is None else password
    try:
        with store.transaction() as session:
            if session.scalar(select(func.count()).select_from(User)):
                return False
            add_user(session, FIRST_ADMIN, ADMIN, secret, by="vergecal")
    except (IntegrityError, StoreError):
        return False  # another process created it between our count and our insert
    if generated:
        log.warning(
            "first admin: user %s, password %s: change it (shown once)", FIRST_ADMIN, secret
        )
    else:
        log.warning("first admin: user %s, password from VERGECAL_ADMIN_PASSWORD", FIRST_ADMIN)
    return True
