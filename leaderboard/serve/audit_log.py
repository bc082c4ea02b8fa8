"""The audit log: who submitted, published or revoked what, when and from where.

record(conn, actor="Lab A", action="submit", target="submission 12", client="10.0.0.5", detail="test")
entries(engine, limit=100)     # newest first
"""

from __future__ import annotations

import time
from typing import Any

import sqlalchemy as sa

from leaderboard.serve.db import audit

ADMIN_CLI = "admin (cli)"


def record(
    conn: sa.Connection, actor: str, action: str, target: str, client: str | None = None, detail: str | None = None
) -> None:
    """Append one line to the audit log (inside the caller's transaction)."""
    conn.execute(
        audit.insert().values(at=time.time(), actor=actor, action=action, target=target, client=client, detail=detail)
    )


def entries(engine: sa.Engine, limit: int = 100) -> list[dict[str, Any]]:
    """The newest ``limit`` lines, newest first."""
    with engine.connect() as conn:
        rows = conn.execute(sa.select(audit).order_by(audit.c.id.desc()).limit(limit)).all()
    return [dict(row._mapping) for row in rows]
