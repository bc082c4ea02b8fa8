"""Alembic's entry point: runs the migrations on the URL :func:`leaderboard.serve.db.upgrade_database` set."""

from __future__ import annotations

from alembic import context

from leaderboard.serve.db import make_engine, metadata

url = context.config.get_main_option("sqlalchemy.url")
assert url is not None  # set by upgrade_database
engine = make_engine(url)
with engine.connect() as connection:
    context.configure(connection=connection, target_metadata=metadata, render_as_batch=True)
    with context.begin_transaction():
        context.run_migrations()
engine.dispose()
