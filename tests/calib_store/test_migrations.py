"""Migrations from an empty database; the models and the migrated schema agree; DB-level rules."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest
from alembic import command
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import Connection, Engine, inspect, text
from sqlalchemy.exc import DBAPIError, IntegrityError

from calib_store.db import DB_FILE, alembic_config, make_engine, open_store, sqlite_url
from calib_store.models import Base

TABLES = {
    "rigs",
    "calibration_versions",
    "activations",
    "datasets",
    "dataset_blobs",
    "blobs",
    "users",
    "audit_log",
}


def test_upgrade_from_empty_creates_every_table_at_head(tmp_path: Path) -> None:
    store = open_store(tmp_path)
    head = ScriptDirectory.from_config(alembic_config(store.engine)).get_current_head()
    with store.engine.connect() as connection:
        assert TABLES <= set(inspect(connection).get_table_names())
        assert MigrationContext.configure(connection).get_current_revision() == head
    assert (tmp_path / DB_FILE).is_file()
    assert (tmp_path / "blobs").is_dir()


def test_autogenerate_finds_no_difference(tmp_path: Path) -> None:
    store = open_store(tmp_path)
    with store.engine.connect() as connection:
        context = MigrationContext.configure(connection, opts={"compare_type": True})
        assert compare_metadata(context, Base.metadata) == []


def test_downgrade_to_base_and_up_again(tmp_path: Path) -> None:
    engine = make_engine(sqlite_url(tmp_path))
    config = alembic_config(engine)
    command.upgrade(config, "head")
    command.downgrade(config, "base")
    with engine.connect() as connection:
        assert not TABLES & set(inspect(connection).get_table_names())
    command.upgrade(config, "head")
    with engine.connect() as connection:
        assert TABLES <= set(inspect(connection).get_table_names())


def test_open_twice_is_idempotent(tmp_path: Path) -> None:
    open_store(tmp_path).close()
    open_store(tmp_path).close()


def test_every_connection_has_wal_busy_timeout_and_foreign_keys(tmp_path: Path) -> None:
    store = open_store(tmp_path)
    for _ in range(2):
        with store.engine.connect() as connection:
            assert connection.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
            assert connection.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
            assert (connection.exec_driver_sql("PRAGMA busy_timeout").scalar() or 0) >= 1000
        store.engine.dispose()


def _insert_version(connection: Connection, state: str) -> None:
    connection.execute(
        text(
            "INSERT INTO calibration_versions (rig_id, kind, medium, parameters, metrics, "
            "created_by, created_at, notes, code_version, state) VALUES "
            "(1, 'stereo', 'air', '{}', '{}', 'ann', '2026-01-01 00:00:00', '', '', :state)"
        ),
        {"state": state},
    )


def _with_rig(tmp_path: Path) -> Engine:
    store = open_store(tmp_path)
    with store.engine.begin() as connection:
        connection.execute(
            text(
                "INSERT INTO rigs (name, cameras, notes, created_at) "
                "VALUES ('tank', '{}', '', '2026-01-01 00:00:00')"
            )
        )
    return store.engine


def test_partial_unique_index_allows_one_active_per_slot(tmp_path: Path) -> None:
    engine = _with_rig(tmp_path)
    with engine.begin() as connection:
        _insert_version(connection, "active")
        _insert_version(connection, "retired")
        _insert_version(connection, "retired")
    with pytest.raises(IntegrityError), engine.begin() as connection:
        _insert_version(connection, "active")


def test_trigger_refuses_changing_a_saved_version(tmp_path: Path) -> None:
    engine = _with_rig(tmp_path)
    with engine.begin() as connection:
        _insert_version(connection, "draft")
        connection.execute(text("UPDATE calibration_versions SET state = 'approved'"))
    changes = (("parameters", "'{\"x\": 1}'"), ("notes", "'x'"), ("rig_id", "2"), ("method", "'x'"))
    for column, value in changes:
        with pytest.raises(IntegrityError, match="immutable"), engine.begin() as connection:
            connection.execute(text(f"UPDATE calibration_versions SET {column} = {value}"))


def test_foreign_keys_are_enforced(tmp_path: Path) -> None:
    engine = _with_rig(tmp_path)
    with pytest.raises(IntegrityError), engine.begin() as connection:
        connection.execute(
            text("INSERT INTO dataset_blobs (dataset_id, name, blob_sha256) VALUES (7, 'a', 'b')")
        )


def test_a_plain_sqlite_client_sees_the_schema(tmp_path: Path) -> None:
    open_store(tmp_path).close()
    with sqlite3.connect(tmp_path / DB_FILE) as connection:
        sql = connection.execute(
            "SELECT sql FROM sqlite_master WHERE name = 'uq_one_active_version'"
        ).fetchone()[0]
    assert "WHERE state = 'active'" in sql


def test_postgresql_migrates_matches_the_models_and_has_the_rules(
    postgres_url: str, tmp_path: Path
) -> None:
    store = open_store(tmp_path, url=postgres_url)
    with store.engine.connect() as connection:
        context = MigrationContext.configure(connection, opts={"compare_type": True})
        assert compare_metadata(context, Base.metadata) == []
    with store.engine.begin() as connection:
        connection.execute(
            text(
                "INSERT INTO rigs (name, cameras, notes, created_at) "
                "VALUES ('tank', '{}', '', now())"
            )
        )
        _insert_version(connection, "active")
        connection.execute(text("UPDATE calibration_versions SET state = 'retired'"))
        _insert_version(connection, "active")
    with pytest.raises(IntegrityError), store.engine.begin() as connection:
        _insert_version(connection, "active")
    with pytest.raises(DBAPIError, match="immutable"), store.engine.begin() as connection:
        connection.execute(text("UPDATE calibration_versions SET notes = 'x'"))
    config = alembic_config(store.engine)
    command.downgrade(config, "base")
    command.upgrade(config, "head")
    store.close()
