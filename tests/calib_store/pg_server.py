"""A throwaway PostgreSQL server for the store tests, when one can be had.

``VERGECAL_TEST_DATABASE_URL`` (a server URL whose user may create databases) is used as given.
Otherwise, if Debian's ``postgresql`` binaries are installed (``initdb``, ``pg_ctl``), a cluster
is created in a temporary folder, listening on a Unix socket there only, for the test session
(as the ``postgres`` user when the tests run as root). Without either the PostgreSQL variants
of the tests are skipped, with the reason. One cluster serves the whole test session, however
many modules use the fixtures (``postgres_base``, ``postgres_url``, imported by the conftest of
``tests/calib_store`` and by the CLI tests).
"""

from __future__ import annotations

import contextlib
import glob
import os
import pwd
import shutil
import subprocess
import tempfile
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

PORT = 54329

_RUNNING: list[str] = []
"""The base URL of the cluster this process started, while it runs (one at a time)."""


def _binary(name: str) -> str | None:
    found = shutil.which(name)
    if found:
        return found
    candidates = sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}"))
    return candidates[-1] if candidates else None


def _as_owner(argv: list[str]) -> list[str]:
    if os.geteuid() != 0:
        return argv
    return ["runuser", "-u", "postgres", "--", *argv]


@contextlib.contextmanager
def postgres_server() -> Iterator[str | None]:
    """Yield a base URL (``postgresql+psycopg://...``) without a database name, or None."""
    url = os.environ.get("VERGECAL_TEST_DATABASE_URL") or (_RUNNING[0] if _RUNNING else None)
    if url:
        yield url
        return
    initdb, pg_ctl = _binary("initdb"), _binary("pg_ctl")
    if initdb is None or pg_ctl is None:
        yield None
        return
    if os.geteuid() == 0:
        try:
            owner = pwd.getpwnam("postgres")
        except KeyError:
            yield None
            return
    folder = Path(tempfile.mkdtemp(prefix="vergecal-pg-"))
    try:
        if os.geteuid() == 0:
            os.chown(folder, owner.pw_uid, owner.pw_gid)
        data = folder / "data"
        subprocess.run(
            _as_owner([initdb, "-D", str(data), "-U", "postgres", "--auth=trust", "-E", "UTF8"]),
            check=True,
            capture_output=True,
        )
        options = f"-k {folder} -p {PORT} -c listen_addresses='' -c fsync=off"
        subprocess.run(
            _as_owner(
                [pg_ctl, "-D", str(data), "-o", options, "-l", str(folder / "log"), "-w", "start"]
            ),
            check=True,
            capture_output=True,
        )
        _RUNNING.append(f"postgresql+psycopg://postgres@/?host={folder}&port={PORT}")
        try:
            yield _RUNNING[0]
        finally:
            _RUNNING.clear()
            subprocess.run(
                _as_owner([pg_ctl, "-D", str(data), "-m", "immediate", "stop"]),
                check=False,
                capture_output=True,
            )
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def fresh_database(base_url: str, name: str) -> str:
    """Create the empty database ``name`` on the server of ``base_url``; return its URL."""
    import psycopg
    from sqlalchemy.engine import make_url

    url = make_url(base_url)
    query = dict(url.query)
    with psycopg.connect(
        host=str(query.get("host", url.host or "")),
        port=int(str(query.get("port", url.port or 5432))),
        user=url.username or "postgres",
        password=url.password or None,
        dbname="postgres",
        autocommit=True,
    ) as connection:
        connection.execute(f'DROP DATABASE IF EXISTS "{name}"')
        connection.execute(f'CREATE DATABASE "{name}"')
    return url.set(database=name).render_as_string(hide_password=False)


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
