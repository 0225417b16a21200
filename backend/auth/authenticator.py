"""Log-in and token checks against the store: the service's one authority on who is asking.

``Authenticator.login`` checks a password (rate-limited, audited) and issues a token;
``Authenticator.user_for_token`` checks a token's signature and expiry and then the user's state
(still there, enabled, same role, same token generation), so a disabled user, a new password or
a changed role ends every older token at once. The user's state comes from
``backend.auth.usercache.UserCache`` (memory, invalidated by every change of a user this process
commits; changes by another process count within ``USER_CACHE_TTL_S``), so a request with a
valid token usually reads no database row: ``user_for_request`` checks it on the event loop and
reads the store in a worker thread only when it must.
"""

from __future__ import annotations

import datetime
import logging
from dataclasses import dataclass

from anyio import to_thread

from backend.auth import tokens
from backend.auth.identity import AuthError, AuthUser, unauthenticated
from backend.auth.ratelimit import FailureLimiter
from backend.auth.usercache import UserCache, UserState
from calib_store import audit
from calib_store.db import Store
from calib_store.models import User
from calib_store.users import authenticate, set_password

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Login:
    """A successful log-in.

    Attributes:
        token: the bearer token.
        user: who logged in.
        expires_at: when the token expires (UTC).
    """

    token: str
    user: AuthUser
    expires_at: datetime.datetime


class Authenticator:
    """Issue and check tokens for the users of ``calib_store``.

    Args:
        key: token signing key (``backend.auth.secret.signing_key``).
        ttl_s: token lifetime, seconds.
        limiter: failed log-ins per user name and per client address.
        users: the users' state in memory (default: a ``UserCache`` with its default lifetime);
            ``users.watch(store)`` must be called once for the store's changes to reach it.
    """

    def __init__(
        self,
        key: bytes,
        *,
        ttl_s: float,
        limiter: FailureLimiter,
        users: UserCache | None = None,
    ) -> None:
        self._key = key
        self.ttl_s = ttl_s
        self.limiter = limiter
        self.users = UserCache(key) if users is None else users

    def login(self, store: Store, name: str, password: str, *, client: str) -> Login:
        """Check ``name`` and ``password`` and issue a token (audited either way).

        Args:
            store: the calibration store holding the users.
            name: user name.
            password: the password given (never stored or logged).
            client: the client's address, for the rate limit and the audit line.

        Raises:
            AuthError: 429 while the name or the address has too many recent failures (not
                audited, so a flood cannot fill the log), 401 for a wrong name or password.
        """
        keys = _limit_keys(name, client)
        self._check_limit(keys, name, client)
        with store.transaction() as session:
            user = authenticate(session, name, password)
            if user is None:
                audit.record(
                    session, who=name, action="auth.login_failed", details={"client": client}
                )
                result: Login | None = None
            else:
                audit.record(
                    session,
                    who=name,
                    action="auth.login",
                    after_id=user.id,
                    details={"client": client},
                )
                result = self.issue(user)
        if result is None:
            self.limiter.fail(keys)
            raise unauthenticated("wrong user name or password")
        self.limiter.forget(keys)
        return result

    def change_password(
        self, store: Store, user: AuthUser, old: str, new: str, *, client: str
    ) -> Login:
        """Change ``user``'s own password (``old`` must match) and issue a new token.

        Every older token of the user ends. A wrong ``old`` counts as a failed log-in.

        Raises:
            AuthError: 429 when rate-limited, 403 for a wrong old password.
        """
        keys = _limit_keys(user.name, client)
        self._check_limit(keys, user.name, client)
        with store.transaction() as session:
            row = authenticate(session, user.name, old)
            if row is None:
                audit.record(
                    session,
                    who=user.name,
                    action="auth.password_failed",
                    details={"client": client},
                )
                result: Login | None = None
            else:
                result = self.issue(set_password(session, user.name, new, by=user.name))
        if result is None:
            self.limiter.fail(keys)
            raise AuthError(403, "the old password is wrong")
        self.limiter.forget(keys)
        return result

    def _check_limit(self, keys: tuple[str, ...], name: str, client: str) -> None:
        wait_s = self.limiter.retry_after_s(keys)
        if wait_s:
            log.warning(
                "log-in of %r from %s refused for %d s: too many failures", name, client, wait_s
            )
            raise AuthError(
                429,
                f"too many failed log-ins: try again in {wait_s} s",
                {"Retry-After": str(wait_s)},
            )

    def issue(self, user: User) -> Login:
        """A new token for the user row ``user``."""
        token, claims = tokens.issue(
            self._key,
            name=user.name,
            role=user.role,
            generation=tokens.generation(self._key, user.password_hash),
            ttl_s=self.ttl_s,
        )
        expires_at = datetime.datetime.fromtimestamp(claims.expires_at_s, datetime.UTC)
        return Login(token=token, user=AuthUser(user.name, user.role), expires_at=expires_at)

    def user_for_token(self, store: Store, token: str) -> AuthUser:
        """The user a bearer token stands for, checked against the user's current state.

        Blocking when the user's state is not in memory (a database read).

        Raises:
            AuthError: 401 when the token is malformed, forged or expired, or the user is gone,
                disabled, has a new password or another role since the token was issued.
        """
        claims = self.verify(token)
        user = self.cached_user(claims)
        return self.load_user(store, claims) if user is None else user

    async def user_for_request(self, store: Store, token: str) -> AuthUser:
        """``user_for_token`` for the event loop: the store is read in a worker thread, only
        when the user's state is not in memory.

        Raises:
            AuthError: as ``user_for_token``.
        """
        claims = self.verify(token)
        user = self.cached_user(claims)
        if user is None:
            user = await to_thread.run_sync(self.load_user, store, claims)
        return user

    def verify(self, token: str) -> tokens.TokenClaims:
        """The claims of ``token`` when signed with this service's key and not expired.

        Raises:
            AuthError: 401 for a malformed, forged or expired token.
        """
        try:
            return tokens.verify(self._key, token)
        except tokens.TokenError as exc:
            raise unauthenticated(str(exc)) from exc

    def cached_user(self, claims: tokens.TokenClaims) -> AuthUser | None:
        """The user of verified ``claims`` from memory; never blocks.

        Returns:
            The user, or None when the user's state must be read from the store (``load_user``).

        Raises:
            AuthError: 401 when the token is revoked (as ``user_for_token``).
        """
        current, state = self.users.cached(claims.name)
        return _admit(claims, state) if current else None

    def load_user(self, store: Store, claims: tokens.TokenClaims) -> AuthUser:
        """The user of verified ``claims``, the user's state read from ``store`` now (blocking).

        Raises:
            AuthError: 401 when the token is revoked (as ``user_for_token``).
        """
        return _admit(claims, self.users.load(store, claims.name))


def _admit(claims: tokens.TokenClaims, state: UserState | None) -> AuthUser:
    """The user of ``claims`` when ``state`` (the user now) still matches the token."""
    if state is None or state.disabled:
        raise unauthenticated(f"user {claims.name!r} is disabled or no longer exists")
    if state.token_generation != claims.generation:
        raise unauthenticated("token revoked (the password changed): log in again")
    if state.role != claims.role:
        raise unauthenticated("the user's role changed: log in again")
    return AuthUser(state.name, state.role)


def _limit_keys(name: str, client: str) -> tuple[str, ...]:
    return (f"user:{name}", f"addr:{client}")
