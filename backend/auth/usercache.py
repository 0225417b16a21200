"""What a token check needs of each user (role, token generation, enabled), kept in memory.

Without it every authenticated request read the user's row (a database session in a worker
thread: about 0.4 ms alone, and a thread hop competing for the GIL with the rig's threads).

Invalidation, so revocation stays what ``backend.auth.authenticator`` promises:

- **this process**: every commit that adds, changes or deletes a ``User`` row through the store's
  session factories (the users routes, a password change, the first admin: any code path) bumps
  ``UserCache.generation`` (SQLAlchemy ``after_flush`` / ``after_commit`` events, installed by
  ``watch``; ORM changes only: nothing here writes users by a bulk ``UPDATE``); an entry read
  under an older generation is read again, so a new password, a disabled user or a changed role
  ends older tokens at the next request, as before;
- **other processes** (a second service on the same PostgreSQL database, ``vergecal store
  restore``, a script writing the database): an entry is trusted for at most ``ttl_s`` seconds
  (``VERGECAL_USER_CACHE_S``, default ``USER_CACHE_TTL_S``), so their changes take effect
  within that time.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from itertools import chain
from typing import Any

from sqlalchemy import event
from sqlalchemy.orm import Session

from backend.auth import tokens
from calib_store.db import Store
from calib_store.models import User
from calib_store.users import get_user, is_disabled

USER_CACHE_TTL_S = 1.0
"""Longest time a user's cached state is trusted, seconds: the delay before a change of the user
made by another process (not this service) ends the user's tokens."""

_CHANGED = "vergecal.users_changed"
"""``Session.info`` flag: this transaction flushed a change of a ``User`` row."""


@dataclass(frozen=True)
class UserState:
    """What a token check needs of one user's row.

    Attributes:
        name: user name.
        role: the user's role now.
        token_generation: ``tokens.generation`` of the user's stored hash now.
        disabled: the account is disabled.
    """

    name: str
    role: str
    token_generation: str
    disabled: bool


@dataclass(frozen=True)
class _Entry:
    state: UserState | None  # None: no such user
    generation: int
    loaded_at_s: float


class UserCache:
    """Users' token-relevant state by name, read from the store once and then from memory.

    Args:
        key: the token signing key (``tokens.generation`` is computed at load).
        ttl_s: longest time an entry is trusted, seconds (changes by other processes); 0: every
            lookup reads the store.
        clock: monotonic seconds (tests pass their own).
    """

    def __init__(
        self,
        key: bytes,
        *,
        ttl_s: float = USER_CACHE_TTL_S,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._key = key
        self.ttl_s = ttl_s
        self._clock = clock
        self._lock = threading.Lock()
        self._entries: dict[str, _Entry] = {}
        self._generation = 0

    @property
    def generation(self) -> int:
        """Bumped by every committed change of a user in this process (and by ``invalidate``)."""
        return self._generation

    def invalidate(self) -> None:
        """Forget every entry: the next lookup of each user reads the store."""
        with self._lock:
            self._generation += 1
            self._entries.clear()

    def cached(self, name: str) -> tuple[bool, UserState | None]:
        """The state of ``name`` from memory, when it is current.

        Returns:
            ``(True, state)`` (state None: no such user) when the entry is of the current
            generation and younger than ``ttl_s``; ``(False, None)`` when the store must be read
            (``load``).
        """
        entry = self._entries.get(name)
        if (
            entry is None
            or entry.generation != self._generation
            or self._clock() - entry.loaded_at_s >= self.ttl_s
        ):
            return False, None
        return True, entry.state

    def load(self, store: Store, name: str) -> UserState | None:
        """The state of ``name`` read from ``store`` now (and kept); None when no such user.

        Blocking (a database read): call it off the event loop.
        """
        generation = self._generation  # before the read: a change committed during it is newer
        loaded_at_s = self._clock()
        with store.sessions() as session:
            row = get_user(session, name)
            state = None if row is None else self._state(row)
        with self._lock:
            if generation == self._generation:
                self._entries[name] = _Entry(state, generation, loaded_at_s)
        return state

    def watch(self, store: Store) -> None:
        """Invalidate on every commit of ``store``'s sessions that changes a ``User`` row."""
        for factory in (store.sessions, store.writers):
            event.listen(factory, "after_flush", _note_user_changes)
            event.listen(factory, "after_commit", self._after_commit)

    def _after_commit(self, session: Session) -> None:
        if session.info.pop(_CHANGED, False):
            self.invalidate()

    def _state(self, row: User) -> UserState:
        return UserState(
            name=row.name,
            role=row.role,
            token_generation=tokens.generation(self._key, row.password_hash),
            disabled=is_disabled(row),
        )


def _note_user_changes(session: Session, _context: Any) -> None:
    """``after_flush``: note whether this flush wrote a ``User`` (the lists are still pre-flush)."""
    if any(isinstance(o, User) for o in chain(session.new, session.dirty, session.deleted)):
        session.info[_CHANGED] = True
