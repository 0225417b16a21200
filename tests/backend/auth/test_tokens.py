"""Tokens: signed, expiring, bound to a generation; forged or altered ones are refused."""

from __future__ import annotations

import base64
import json

import pytest

from backend.auth import tokens

KEY = b"k" * 32


def test_a_token_round_trips_and_carries_its_claims() -> None:
    token, claims = tokens.issue(KEY, name="ann", role="lab", generation="g1", ttl_s=60, now_s=1000)
    assert claims.expires_at_s == 1060
    assert tokens.verify(KEY, token, now_s=1059.9) == claims


def test_an_expired_token_is_refused() -> None:
    token, _ = tokens.issue(KEY, name="ann", role="lab", generation="g1", ttl_s=60, now_s=1000)
    with pytest.raises(tokens.TokenError, match="expired"):
        tokens.verify(KEY, token, now_s=1060)


def test_another_key_or_an_altered_payload_is_refused() -> None:
    token, _ = tokens.issue(KEY, name="ann", role="support", generation="g", ttl_s=60, now_s=0)
    with pytest.raises(tokens.TokenError, match="signature"):
        tokens.verify(b"x" * 32, token, now_s=1)
    body, signature = token.split(".")
    payload = json.loads(base64.urlsafe_b64decode(body + "=" * (-len(body) % 4)))
    payload["role"] = "admin"
    forged = base64.urlsafe_b64encode(json.dumps(payload).encode()).rstrip(b"=").decode()
    with pytest.raises(tokens.TokenError, match="signature"):
        tokens.verify(KEY, f"{forged}.{signature}", now_s=1)


@pytest.mark.parametrize("token", ["", "abc", "a.", ".b", "a.b.c", "é.ü", "a.!!!"])
def test_garbage_is_malformed_or_unsigned(token: str) -> None:
    with pytest.raises(tokens.TokenError):
        tokens.verify(KEY, token, now_s=0)


def test_the_generation_follows_the_stored_hash_and_the_key() -> None:
    assert tokens.generation(KEY, "scrypt$a") == tokens.generation(KEY, "scrypt$a")
    assert tokens.generation(KEY, "scrypt$a") != tokens.generation(KEY, "scrypt$b")
    assert tokens.generation(KEY, "scrypt$a") != tokens.generation(b"y" * 32, "scrypt$a")
