"""Store fixtures: a SQLite store in tmp_path always; the same tests on PostgreSQL when a server
can be had (``tests/calib_store/pg_server.py``), else those variants are skipped."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from calib_store.db import Store, open_store
from tests.calib_store.pg_server import postgres_base, postgres_url

__all__ = ["any_store", "postgres_base", "postgres_url", "store"]


@pytest.fixture
def store(tmp_path: Path) -> Iterator[Store]:
    """A fresh SQLite store in ``tmp_path`` (a real file), closed after the test."""
    opened = open_store(tmp_path)
    yield opened
    opened.close()


@pytest.fixture(params=["sqlite", "postgresql"])
def any_store(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Store]:
    """A fresh store on SQLite, then on PostgreSQL (blobs in ``tmp_path`` either way)."""
    url = request.getfixturevalue("postgres_url") if request.param == "postgresql" else None
    opened = open_store(tmp_path, url=url)
    yield opened
    opened.close()
