"""The store's database: an engine from a data directory or a URL, sessions, migrations to head.

SQLite is the embedded default: ``DATA_DIR/vergecal.db``, every connection in WAL mode with a busy
timeout and foreign keys on (set by a ``connect`` listener). A writer's transaction
(``Store.transaction``) opens with ``BEGIN IMMEDIATE``, so two writers queue on the busy timeout
instead of failing when a read turns into a write; readers (``Store.sessions``) use a plain
``BEGIN`` and never wait for a writer (WAL). Any other SQLAlchemy URL (PostgreSQL for a shared
lab server) is used as given. ``open_store`` migrates the schema to the newest Alembic revision
before it returns.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.orm import Session, sessionmaker

log = logging.getLogger(__name__)

DB_FILE = "vergecal.db"
"""Name of the SQLite database file under the data directory."""

BLOBS_DIR = "blobs"
"""Folder of the content-addressed files under the data directory."""

BUSY_TIMEOUT_S = 30.0
"""How long a SQLite connection waits for another writer's lock before it gives up."""

WRITE_OPTION = "vergecal_write"
"""Execution option of a writer's connections: SQLite opens their transactions IMMEDIATE."""

MIGRATIONS = Path(__file__).resolve().parent / "migrations"


class StoreError(Exception):
    """The store refuses an operation (unknown id, illegal state change, bad input); one line."""


def sqlite_url(data_dir: Path) -> str:
    """The URL of the SQLite database under ``data_dir``."""
    return f"sqlite:///{(Path(data_dir) / DB_FILE).resolve()}"


def make_engine(url: str, *, busy_timeout_s: float = BUSY_TIMEOUT_S) -> Engine:
    """An engine for ``url``; SQLite connections get WAL, a busy timeout and foreign keys.

    Args:
        url: SQLAlchemy URL (``sqlite:///PATH`` or ``postgresql+psycopg://...``).
        busy_timeout_s: seconds a SQLite connection waits on another writer's lock.
    """
    engine = create_engine(url)
    if engine.dialect.name == "sqlite":
        _configure_sqlite(engine, busy_timeout_s)
    return engine


def _configure_sqlite(engine: Engine, busy_timeout_s: float) -> None:
    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection: Any, _record: Any) -> None:
        # Autocommit at the driver level: SQLAlchemy's "begin" listener below opens transactions.
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        cursor.execute(f"PRAGMA busy_timeout = {int(busy_timeout_s * 1000)}")
        cursor.execute("PRAGMA journal_mode = WAL")
        cursor.execute("PRAGMA synchronous = FULL")
        cursor.execute("PRAGMA foreign_keys = ON")
        cursor.close()

    @event.listens_for(engine, "begin")
    def _on_begin(connection: Any) -> None:
        immediate = connection.get_execution_options().get(WRITE_OPTION, False)
        connection.exec_driver_sql("BEGIN IMMEDIATE" if immediate else "BEGIN")


@dataclass(frozen=True)
class Store:
    """An open store: its engine, session factory and data directory.

    Attributes:
        engine: the SQLAlchemy engine (migrated to head).
        sessions: the session factory for readers.
        writers: the session factory for writers (``transaction``).
        data_dir: the folder holding ``vergecal.db`` (when SQLite) and ``blobs/``.
    """

    engine: Engine
    sessions: sessionmaker[Session]
    writers: sessionmaker[Session]
    data_dir: Path

    @property
    def blobs_dir(self) -> Path:
        """``DATA_DIR/blobs``: the content-addressed files."""
        return self.data_dir / BLOBS_DIR

    @property
    def sqlite_path(self) -> Path | None:
        """The SQLite database file, or None for another database."""
        if self.engine.dialect.name != "sqlite" or not self.engine.url.database:
            return None
        return Path(self.engine.url.database)

    @contextlib.contextmanager
    def transaction(self) -> Iterator[Session]:
        """A writer's session in one transaction: committed at the end, rolled back on error."""
        with self.writers.begin() as session:
            yield session

    def close(self) -> None:
        """Release every pooled connection."""
        self.engine.dispose()


def open_store(data_dir: str | Path, *, url: str | None = None, migrate: bool = True) -> Store:
    """Open (creating if needed) the store under ``data_dir`` and migrate it to head.

    Args:
        data_dir: folder for ``vergecal.db`` and ``blobs/``; created if missing.
        url: a database URL instead of the SQLite file (blobs stay under ``data_dir``).
        migrate: run the Alembic migrations up to head (the default).

    Raises:
        StoreError: the folder cannot be created.
    """
    data_dir = Path(data_dir)
    try:
        (data_dir / BLOBS_DIR).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StoreError(f"cannot create the data directory {data_dir}: {exc.strerror}") from None
    engine = make_engine(url or sqlite_url(data_dir))
    if migrate:
        upgrade(engine)
    return Store(
        engine=engine,
        sessions=sessionmaker(engine, expire_on_commit=False),
        writers=sessionmaker(
            engine.execution_options(**{WRITE_OPTION: True}), expire_on_commit=False
        ),
        data_dir=data_dir.resolve(),
    )


def alembic_config(engine: Engine) -> Any:
    """An Alembic ``Config`` for the package's migrations, bound to ``engine`` (no alembic.ini)."""
    from alembic.config import Config

    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS))
    config.attributes["engine"] = engine
    return config


def upgrade(engine: Engine, revision: str = "head") -> None:
    """Migrate the database of ``engine`` to ``revision`` (default: the newest)."""
    from alembic import command

    command.upgrade(alembic_config(engine), revision)
