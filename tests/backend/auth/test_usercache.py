"""The users' state in memory: a token check reads no row, yet every revocation still holds.

Real SQLite stores in ``tmp_path``; the cache's clock is the test's own (no waiting). "Another
process" is a second ``Store`` opened on the same database file: its commits are not watched,
exactly as a second service or a script would be.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import event

from backend.auth import accounts, tokens
from backend.auth.authenticator import Authenticator
from backend.auth.identity import AuthError
from backend.auth.ratelimit import FailureLimiter
from backend.auth.usercache import UserCache
from calib_store import audit, users
from calib_store.db import Store, open_store

KEY = b"k" * 32
LONG_S = 3600.0
"""A cache lifetime no test reaches: only the generation can explain a refusal."""


class Clock:
    """Monotonic seconds the test moves by hand."""

    def __init__(self) -> None:
        self.now_s = 1000.0

    def __call__(self) -> float:
        return self.now_s


@pytest.fixture
def store(tmp_path: Path) -> Iterator[Store]:
    opened = open_store(tmp_path / "var")
    with opened.transaction() as session:
        users.add_user(session, "admin", "admin", "admin-password", by="test")
        users.add_user(session, "olga", "operator", "olga-password", by="test")
    yield opened
    opened.close()


def _authenticator(
    store: Store, *, ttl_s: float = LONG_S, clock: Clock | None = None
) -> Authenticator:
    cache = UserCache(KEY, ttl_s=ttl_s, clock=clock or Clock())
    cache.watch(store)
    return Authenticator(KEY, ttl_s=600.0, limiter=FailureLimiter(5, 60.0), users=cache)


def _token(auth: Authenticator, store: Store, name: str) -> str:
    with store.sessions() as session:
        row = users.get_user(session, name)
        assert row is not None
        return auth.issue(row).token


def _count_user_reads(store: Store) -> list[str]:
    """Statements on the users table from now on (appended as they run)."""
    seen: list[str] = []

    @event.listens_for(store.engine, "before_cursor_execute")
    def _note(_conn, _cursor, statement, *_args) -> None:
        if "FROM users" in statement:
            seen.append(statement)

    return seen


def _refusal(auth: Authenticator, store: Store, token: str) -> str:
    with pytest.raises(AuthError) as refused:
        auth.user_for_token(store, token)
    assert refused.value.status == 401
    return refused.value.detail


def test_a_known_user_is_checked_from_memory_after_the_first_request(store: Store) -> None:
    auth = _authenticator(store)
    token = _token(auth, store, "olga")
    claims = auth.verify(token)
    assert auth.cached_user(claims) is None  # nothing in memory yet
    reads = _count_user_reads(store)
    assert auth.user_for_token(store, token).role == "operator"
    assert len(reads) == 1
    for _ in range(5):
        assert auth.user_for_token(store, token).name == "olga"
    assert len(reads) == 1
    assert auth.cached_user(claims) is not None


def test_commits_that_do_not_touch_a_user_keep_the_cache(store: Store) -> None:
    auth = _authenticator(store)
    token = _token(auth, store, "olga")
    auth.user_for_token(store, token)
    generation = auth.users.generation
    with store.transaction() as session:
        audit.record(session, who="olga", action="auth.login")
    auth.login(store, "admin", "admin-password", client="127.0.0.1")  # an audit line too
    assert auth.users.generation == generation
    assert auth.cached_user(auth.verify(token)) is not None


def test_a_role_change_in_this_process_ends_the_token_at_once(store: Store) -> None:
    auth = _authenticator(store)
    token = _token(auth, store, "olga")
    auth.user_for_token(store, token)
    accounts.change_role(store, "olga", "lab", by="admin")
    assert "role changed" in _refusal(auth, store, token)
    assert auth.user_for_token(store, _token(auth, store, "olga")).role == "lab"


def test_a_new_password_or_disabling_ends_the_token_at_once(store: Store) -> None:
    auth = _authenticator(store)
    token = _token(auth, store, "olga")
    auth.user_for_token(store, token)
    accounts.reset_password(store, "olga", "olga-new-password", by="admin")
    assert "revoked" in _refusal(auth, store, token)

    fresh = _token(auth, store, "olga")
    auth.user_for_token(store, fresh)
    accounts.disable_account(store, "olga", by="admin")
    assert "disabled" in _refusal(auth, store, fresh)


def test_a_changed_own_password_ends_the_older_token_at_once(store: Store) -> None:
    auth = _authenticator(store)
    old = _token(auth, store, "olga")
    user = auth.user_for_token(store, old)
    new = auth.change_password(
        store, user, "olga-password", "olga-new-password", client="127.0.0.1"
    )
    assert "revoked" in _refusal(auth, store, old)
    assert auth.user_for_token(store, new.token).name == "olga"


def test_a_rolled_back_change_is_never_seen(store: Store) -> None:
    auth = _authenticator(store)
    token = _token(auth, store, "olga")
    auth.user_for_token(store, token)
    with pytest.raises(AuthError):
        accounts.change_role(store, "admin", "support", by="admin")  # the last admin: 409
    assert auth.user_for_token(store, token).role == "operator"


def test_an_expired_or_forged_token_is_refused_even_when_its_user_is_in_memory(
    store: Store,
) -> None:
    auth = _authenticator(store)
    token = _token(auth, store, "olga")
    user = auth.user_for_token(store, token)
    with store.sessions() as session:
        row = users.get_user(session, "olga")
        assert row is not None
        gen = tokens.generation(KEY, row.password_hash)
    expired, _ = tokens.issue(
        KEY, name="olga", role=user.role, generation=gen, ttl_s=60.0, now_s=0.0
    )
    assert "expired" in _refusal(auth, store, expired)
    forged, _ = tokens.issue(b"x" * 32, name="olga", role=user.role, generation=gen, ttl_s=60)
    assert "signature" in _refusal(auth, store, forged)


def test_a_change_by_another_process_counts_once_the_entry_is_older_than_its_lifetime(
    store: Store,
) -> None:
    clock = Clock()
    auth = _authenticator(store, ttl_s=1.0, clock=clock)
    token = _token(auth, store, "olga")
    auth.user_for_token(store, token)
    other = open_store(store.data_dir)  # another process: its commits are not watched here
    try:
        with other.transaction() as session:
            users.set_role(session, "olga", "support", by="script")
    finally:
        other.close()
    clock.now_s += 0.5
    assert auth.user_for_token(store, token).role == "operator"  # within the lifetime
    clock.now_s += 0.5
    assert "role changed" in _refusal(auth, store, token)


def test_a_zero_lifetime_reads_the_row_on_every_request(store: Store) -> None:
    auth = _authenticator(store, ttl_s=0.0)
    token = _token(auth, store, "olga")
    reads = _count_user_reads(store)
    for _ in range(3):
        auth.user_for_token(store, token)
    assert len(reads) == 3


def test_an_entry_read_while_a_change_commits_is_not_kept(store: Store) -> None:
    cache = UserCache(KEY, ttl_s=LONG_S, clock=Clock())
    cache.watch(store)

    @event.listens_for(store.engine, "before_cursor_execute")
    def _change_meanwhile(_conn, _cursor, statement, *_args) -> None:
        if "FROM users" in statement:
            cache.invalidate()  # a change committed while this read runs

    state = cache.load(store, "olga")
    assert state is not None and state.role == "operator"
    assert cache.cached("olga") == (False, None)  # read again next time
