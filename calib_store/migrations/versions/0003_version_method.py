"""The method of a calibration version (chessboard, scale, maris, refractive, ...), a column.

``calibration_versions.method`` says how a stereo version was made (``calib_store.calibration.
calibration_method``; null for the other kinds), so lab staff can list and filter by it without
reading every document. Existing versions are filled in from their documents. The immutability
trigger is re-created to cover the new column.

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-14
"""

from __future__ import annotations

import json
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

from calib_store.calibration import calibration_method

revision: str = "0003"
down_revision: str | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

COLUMNS_0001 = (
    "rig_id, kind, medium, verge_steps, parameters, metrics, created_by, created_at, notes, "
    "code_version, parent_id, dataset_id"
)
MESSAGE = "calibration versions are immutable: only their state changes"


def upgrade() -> None:
    op.add_column("calibration_versions", sa.Column("method", sa.String(length=40), nullable=True))
    _fill_methods()
    _replace_trigger(f"{COLUMNS_0001}, method")


def downgrade() -> None:
    _replace_trigger(COLUMNS_0001)
    # a plain DROP COLUMN (SQLite >= 3.35): a batch rebuild of the table would lose its trigger
    op.drop_column("calibration_versions", "method")


def _fill_methods() -> None:
    """Set ``method`` of every stereo version from its document (the old trigger allows it)."""
    connection = op.get_bind()
    rows = connection.execute(
        sa.text("SELECT id, parameters FROM calibration_versions WHERE kind = 'stereo'")
    ).all()
    for version_id, parameters in rows:
        doc = json.loads(parameters) if isinstance(parameters, str) else parameters
        connection.execute(
            sa.text("UPDATE calibration_versions SET method = :method WHERE id = :id"),
            {"method": calibration_method(doc), "id": version_id},
        )


def _replace_trigger(columns: str) -> None:
    """Re-create the trigger that refuses an UPDATE of ``columns`` (PostgreSQL: same function)."""
    postgresql = op.get_context().dialect.name == "postgresql"
    op.execute(
        "DROP TRIGGER IF EXISTS calibration_versions_immutable"
        + (" ON calibration_versions" if postgresql else "")
    )
    if postgresql:
        op.execute(
            f"CREATE TRIGGER calibration_versions_immutable BEFORE UPDATE OF {columns} "
            "ON calibration_versions FOR EACH ROW EXECUTE FUNCTION calibration_versions_immutable()"
        )
    else:
        op.execute(
            f"CREATE TRIGGER calibration_versions_immutable BEFORE UPDATE OF {columns} "
            f"ON calibration_versions BEGIN SELECT RAISE(ABORT, '{MESSAGE}'); END"
        )
