"""Signed, expiring bearer tokens: ``PAYLOAD.SIGNATURE``, both base64url without padding.

The payload is JSON ``{"sub": name, "role": role, "exp": UTC seconds, "gen": generation}``; the
signature is HMAC-SHA256 of the encoded payload under the service's signing key. ``gen`` is
``generation(key, password_hash)``: it changes whenever the user's stored hash does (new password,
disabled account), so checking it against the user's row on each request ends old tokens.
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import hmac
import json
import time
from dataclasses import dataclass


class TokenError(ValueError):
    """A token is malformed, forged or expired; the message says which, in one line."""


@dataclass(frozen=True)
class TokenClaims:
    """What a valid token says.

    Attributes:
        name: user name.
        role: the user's role when the token was issued.
        expires_at_s: expiry, UTC seconds since the epoch.
        generation: the user's token generation when it was issued (``generation``).
    """

    name: str
    role: str
    expires_at_s: float
    generation: str


def generation(key: bytes, password_hash: str) -> str:
    """The token generation of a user whose stored hash string is ``password_hash`` (16 hex)."""
    return hmac.new(key, b"gen:" + password_hash.encode("utf-8"), hashlib.sha256).hexdigest()[:16]


def issue(
    key: bytes, *, name: str, role: str, generation: str, ttl_s: float, now_s: float | None = None
) -> tuple[str, TokenClaims]:
    """A new token for ``name`` valid for ``ttl_s`` seconds from ``now_s`` (default: now).

    Returns:
        The token string and its claims.
    """
    now = time.time() if now_s is None else now_s
    claims = TokenClaims(name=name, role=role, expires_at_s=now + ttl_s, generation=generation)
    payload = {"sub": name, "role": role, "exp": claims.expires_at_s, "gen": generation}
    body = _b64(json.dumps(payload, separators=(",", ":"), sort_keys=True).encode("utf-8"))
    return f"{body}.{_b64(_sign(key, body))}", claims


def verify(key: bytes, token: str, *, now_s: float | None = None) -> TokenClaims:
    """The claims of ``token`` when its signature is ``key``'s and it has not expired.

    Raises:
        TokenError: malformed, bad signature, or expired.
    """
    body, dot, signature = token.partition(".")
    if not dot or not body or not signature:
        raise TokenError("malformed token")
    try:
        given = _unb64(signature)
    except ValueError as exc:
        raise TokenError("malformed token") from exc
    if not hmac.compare_digest(given, _sign(key, body)):
        raise TokenError("invalid token signature")
    try:
        payload = json.loads(_unb64(body))
        claims = TokenClaims(
            name=str(payload["sub"]),
            role=str(payload["role"]),
            expires_at_s=float(payload["exp"]),
            generation=str(payload["gen"]),
        )
    except (ValueError, KeyError, TypeError) as exc:
        raise TokenError("malformed token") from exc
    now = time.time() if now_s is None else now_s
    if now >= claims.expires_at_s:
        raise TokenError("token expired: log in again")
    return claims


def _sign(key: bytes, body: str) -> bytes:
    return hmac.new(key, body.encode("utf-8"), hashlib.sha256).digest()


def _b64(data: bytes) -> str:
    return base64.urlsafe_b64encode(data).rstrip(b"=").decode("ascii")


def _unb64(text: str) -> bytes:
    try:
        return base64.urlsafe_b64decode(text + "=" * (-len(text) % 4))
    except (binascii.Error, UnicodeEncodeError) as exc:
        raise ValueError("not base64url") from exc
