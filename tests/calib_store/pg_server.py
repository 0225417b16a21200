"""A throwaway PostgreSQL server for the store tests, when one can be had.

``VERGECAL_TEST_DATABASE_URL`` (a server URL whose user may create databases) is used as given.
Otherwise, if Debian's ``postgresql`` binaries are installed (``initdb``, ``pg_ctl``), a cluster
is created in a temporary folder, listening on a Unix socket there only, for the test session
(as the ``postgres`` user when the tests run as root). Without either the PostgreSQL variants
of the tests are skipped, with the reason.
"""

from __future__ import annotations

import contextlib
import glob
import os
import pwd
import shutil
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path

PORT = 54329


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
    url = os.environ.get("VERGECAL_TEST_DATABASE_URL")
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
        try:
            yield f"postgresql+psycopg://postgres@/?host={folder}&port={PORT}"
        finally:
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
