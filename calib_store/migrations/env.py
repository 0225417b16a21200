"""Alembic environment of the store: the engine comes from ``calib_store.db.alembic_config``."""

from __future__ import annotations

from alembic import context

from calib_store.models import Base

config = context.config
target_metadata = Base.metadata


def run_migrations_online() -> None:
    """Run the migrations on the engine the caller put in ``config.attributes['engine']``."""
    engine = config.attributes["engine"]
    with engine.connect() as connection:
        context.configure(
            connection=connection,
            target_metadata=target_metadata,
            render_as_batch=connection.dialect.name == "sqlite",
            compare_type=True,
        )
        with context.begin_transaction():
            context.run_migrations()


if context.is_offline_mode():
    raise RuntimeError("the store's migrations run online only (calib_store.db.upgrade)")
run_migrations_online()
