"""Authentication at service start: the signing key, the first admin, the authenticator."""

from __future__ import annotations

from pydantic import SecretStr

from backend.auth.authenticator import Authenticator
from backend.auth.first_admin import ensure_first_admin
from backend.auth.ratelimit import FailureLimiter
from backend.auth.redact import redact_tokens
from backend.auth.secret import signing_key
from backend.auth.usercache import UserCache
from backend.config import Settings
from calib_store.db import Store


def start_auth(settings: Settings, store: Store) -> Authenticator:
    """The authenticator of the service (``app.state.auth``, its user cache watching ``store``);
    creates the first admin if needed and keeps WebSocket tokens out of the server's log lines.

    Raises:
        SecretError: the configured or stored signing key is unusable.
    """
    key = signing_key(_plain(settings.secret_key), settings.data_dir)
    redact_tokens()
    ensure_first_admin(store, _plain(settings.admin_password))
    limiter = FailureLimiter(settings.login_max_failures, settings.login_window_s)
    users = UserCache(key, ttl_s=settings.user_cache_s)
    users.watch(store)
    return Authenticator(key, ttl_s=settings.token_ttl_s, limiter=limiter, users=users)


def _plain(value: SecretStr | str | None) -> str | None:
    """The text of a setting that may be a ``SecretStr`` (or a plain ``str`` from an override)."""
    return value.get_secret_value() if isinstance(value, SecretStr) else value
