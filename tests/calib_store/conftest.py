"""Store fixtures: a SQLite store in tmp_path always; the same tests on PostgreSQL when a server
can be had (``tests/calib_store/pg_server.py``), else those variants are skipped."""

from __future__ import annotations

import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from calib_store.db import Store, open_store
from tests.calib_store.pg_server import fresh_database, postgres_server


@pytest.fixture
def store(tmp_path: Path) -> Iterator[Store]:
    """A fresh SQLite store in ``tmp_path`` (a real file), closed after the test."""
    opened = open_store(tmp_path)
    yield opened
    opened.close()


@pytest.fixture(scope="session")
def postgres_base() -> Iterator[str | None]:
    """The URL of a PostgreSQL server for this test session, or None."""
    with postgres_server() as url:
        yield url


@pytest.fixture
def postgres_url(postgres_base: str | None) -> str:
    """The URL of a new empty PostgreSQL database (the test is skipped without a server)."""
    if postgres_base is None:
        pytest.skip("no PostgreSQL: install Debian's postgresql or set VERGECAL_TEST_DATABASE_URL")
    return fresh_database(postgres_base, f"vergecal_{uuid.uuid4().hex[:12]}")


@pytest.fixture(params=["sqlite", "postgresql"])
def any_store(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Store]:
    """A fresh store on SQLite, then on PostgreSQL (blobs in ``tmp_path`` either way)."""
    url = request.getfixturevalue("postgres_url") if request.param == "postgresql" else None
    opened = open_store(tmp_path, url=url)
    yield opened
    opened.close()
