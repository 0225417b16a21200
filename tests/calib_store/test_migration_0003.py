"""Migration 0003: the ``method`` column, filled in from the documents of existing versions, under
the immutability trigger; from 0002 with data, and down again (SQLite and PostgreSQL)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from alembic import command
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import Engine, inspect, text
from sqlalchemy.exc import DBAPIError

from calib_store import versions
from calib_store.db import alembic_config, make_engine, open_store, sqlite_url
from calib_store.models import Base
from tests.calib_store.store_docs import stereo_doc

DOCS = {
    "chessboard": stereo_doc(),
    "maris": {**stereo_doc(medium="water"), "underwater": {"method": "maris", "dK1": 0.1}},
    "imported": {**stereo_doc(), "imported": {"format": "kalibr"}},
}


def _engine(request: pytest.FixtureRequest, tmp_path: Path) -> Engine:
    if request.param == "postgresql":
        return make_engine(request.getfixturevalue("postgres_url"))
    return make_engine(sqlite_url(tmp_path))


@pytest.fixture(params=["sqlite", "postgresql"])
def engine(request: pytest.FixtureRequest, tmp_path: Path) -> Engine:
    return _engine(request, tmp_path)


def _insert(engine: Engine, kind: str, doc: dict[str, object]) -> None:
    with engine.begin() as connection:
        connection.execute(
            text(
                "INSERT INTO calibration_versions (rig_id, kind, medium, parameters, metrics, "
                "created_by, created_at, notes, code_version, state) VALUES (1, :kind, 'air', "
                ":doc, '{}', 'ann', '2026-01-01 00:00:00', '', '', 'draft')"
            ),
            {"kind": kind, "doc": json.dumps(doc)},
        )


def _methods(engine: Engine) -> list[tuple[str, str | None]]:
    with engine.connect() as connection:
        rows = connection.execute(
            text("SELECT kind, method FROM calibration_versions ORDER BY id")
        ).all()
    return [(kind, method) for kind, method in rows]


def test_0003_fills_in_the_methods_of_versions_saved_under_0002(
    engine: Engine, tmp_path: Path
) -> None:
    config = alembic_config(engine)
    command.upgrade(config, "0002")
    with engine.begin() as connection:
        connection.execute(
            text(
                "INSERT INTO rigs (name, cameras, notes, created_at) "
                "VALUES ('tank', '{}', '', '2026-01-01 00:00:00')"
            )
        )
    for doc in DOCS.values():
        _insert(engine, "stereo", doc)
    _insert(engine, "distance_curve", {"kind": "distance_curve", "a": 1.0})
    command.upgrade(config, "head")
    assert _methods(engine) == [
        ("stereo", "chessboard"),
        ("stereo", "maris"),
        ("stereo", "imported"),
        ("distance_curve", None),
    ]
    with engine.connect() as connection:
        context = MigrationContext.configure(connection, opts={"compare_type": True})
        assert compare_metadata(context, Base.metadata) == []
    with pytest.raises(DBAPIError, match="immutable"), engine.begin() as connection:
        connection.execute(text("UPDATE calibration_versions SET method = 'scale'"))

    command.downgrade(config, "0002")
    with engine.connect() as connection:
        columns = {c["name"] for c in inspect(connection).get_columns("calibration_versions")}
    assert "method" not in columns
    with pytest.raises(DBAPIError, match="immutable"), engine.begin() as connection:
        connection.execute(text("UPDATE calibration_versions SET notes = 'changed'"))
    with engine.begin() as connection:  # the state still moves
        connection.execute(text("UPDATE calibration_versions SET state = 'approved'"))
    command.upgrade(config, "head")
    assert [m for _, m in _methods(engine)] == ["chessboard", "maris", "imported", None]
    engine.dispose()


def test_saved_versions_get_their_method_and_list_filters_by_it(tmp_path: Path) -> None:
    store = open_store(tmp_path)
    with store.transaction() as session:
        for doc in DOCS.values():
            versions.save_version(session, "tank", "stereo", doc["medium"], doc, created_by="ann")
        versions.save_version(
            session, "tank", "distance_curve", "water", {"kind": "distance_curve"}, created_by="ann"
        )
    with store.sessions() as session:
        assert [versions.version_dict(v)["method"] for v in versions.list_versions(session)] == [
            "chessboard",
            "maris",
            "imported",
            None,
        ]
        assert [v.id for v in versions.list_versions(session, method="maris")] == [2]
        with pytest.raises(versions.StoreError, match="method must be one of"):
            versions.list_versions(session, method="magic")
    store.close()
