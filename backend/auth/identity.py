"""Who is asking: the authenticated user, and the refusals of authentication and authorisation."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class AuthUser:
    """An authenticated user, checked against the user's row for this request.

    Attributes:
        name: user name (the ``who`` of audit lines).
        role: ``operator``, ``support``, ``lab`` or ``admin``.
    """

    name: str
    role: str


class AuthError(Exception):
    """A request refused by authentication (401), authorisation (403) or the rate limit (429).

    Attributes:
        status: HTTP status code.
        detail: one-line message for the JSON ``detail`` field.
        headers: extra response headers (``WWW-Authenticate``, ``Retry-After``).
    """

    def __init__(self, status: int, detail: str, headers: dict[str, str] | None = None) -> None:
        super().__init__(detail)
        self.status = status
        self.detail = detail
        self.headers = dict(headers or {})


def unauthenticated(detail: str) -> AuthError:
    """A 401 with the ``WWW-Authenticate: Bearer`` challenge."""
    return AuthError(401, detail, {"WWW-Authenticate": "Bearer"})


def forbidden(user: AuthUser, allowed: frozenset[str]) -> AuthError:
    """A 403 saying which roles may do this."""
    roles = ", ".join(sorted(allowed))
    return AuthError(403, f"role {user.role!r} may not do this (needs one of: {roles})")
