"""The admin's operations (``llmrg-data serve admin ...``): teams, tokens, limits, publishing, the audit log.

token = create_team(engine, "Lab A")          # the token, to show once (only its hash is stored)
revoke_tokens(engine, "Lab A", new=True)      # every token of the team revoked; with new=True a fresh one
set_limit(engine, "Lab A", 10)                # submissions per split per UTC day (None: the server's)
list_teams(engine)
queue_publish(engine, settings, 12, publish=True)   # the worker adds it to the board
"""

from __future__ import annotations

import time
from typing import Any

import sqlalchemy as sa

from leaderboard.serve import audit_log
from leaderboard.serve.db import begin, submissions, teams, tokens
from leaderboard.serve.settings import ServeSettings
from leaderboard.serve.tokens import new_token, token_hash
from llmrg_data.errors import InputError

ADMIN = {"id": 0, "name": audit_log.ADMIN_CLI, "is_admin": True}


def _check_team_name(name: str) -> str:
    cleaned = " ".join(name.split())
    if not cleaned or len(cleaned) > 100:
        raise InputError(None, f"team name {name!r} must be 1-100 characters")
    return cleaned


def _team_id(conn: sa.Connection, name: str) -> int:
    found = conn.execute(sa.select(teams.c.id).where(teams.c.name == name)).scalar()
    if found is None:
        raise InputError(None, f"no team named {name!r} (llmrg-data serve admin list shows them)")
    return int(found)


def _add_token(conn: sa.Connection, team_id: int) -> str:
    token = new_token()
    conn.execute(tokens.insert().values(team_id=team_id, token_hash=token_hash(token), created_at=time.time()))
    return token


def create_team(engine: sa.Engine, name: str, is_admin: bool = False) -> str:
    """Create a team and its first token; returns the token (shown once)."""
    name = _check_team_name(name)
    with begin(engine) as conn:
        if conn.execute(sa.select(teams.c.id).where(teams.c.name == name)).first() is not None:
            raise InputError(None, f"a team named {name!r} exists (revoke-token --new gives it a fresh token)")
        result = conn.execute(teams.insert().values(name=name, is_admin=is_admin, created_at=time.time()))
        assert result.inserted_primary_key is not None
        token = _add_token(conn, int(result.inserted_primary_key[0]))
        audit_log.record(conn, audit_log.ADMIN_CLI, "create-team", name, None, "admin" if is_admin else None)
    return token


def revoke_tokens(engine: sa.Engine, name: str, new: bool = False) -> tuple[int, str | None]:
    """Revoke every token of a team; returns (how many, the new token or None)."""
    with begin(engine) as conn:
        team_id = _team_id(conn, name)
        revoked = conn.execute(
            tokens.update()
            .where(tokens.c.team_id == team_id, tokens.c.revoked_at.is_(None))
            .values(revoked_at=time.time())
        ).rowcount
        token = _add_token(conn, team_id) if new else None
        audit_log.record(conn, audit_log.ADMIN_CLI, "revoke-token", name, None, f"{revoked} revoked, new: {bool(new)}")
    return revoked, token


def set_limit(engine: sa.Engine, name: str, limit: int | None) -> None:
    """A team's own submissions per split per day (None: the server's --daily-limit)."""
    if limit is not None and limit < 0:
        raise InputError(None, f"the limit must be >= 0, got {limit}")
    with begin(engine) as conn:
        team_id = _team_id(conn, name)
        conn.execute(teams.update().where(teams.c.id == team_id).values(daily_limit=limit))
        audit_log.record(conn, audit_log.ADMIN_CLI, "set-limit", name, None, str(limit))


def list_teams(engine: sa.Engine) -> list[dict[str, Any]]:
    """Every team with its token count, its limit and its submission count."""
    with engine.connect() as conn:
        live = (
            sa.select(sa.func.count())
            .select_from(tokens)
            .where(tokens.c.team_id == teams.c.id, tokens.c.revoked_at.is_(None))
            .scalar_subquery()
        )
        count = sa.select(sa.func.count()).select_from(submissions).where(submissions.c.team_id == teams.c.id)
        rows = conn.execute(
            sa.select(teams, live.label("tokens"), count.scalar_subquery().label("submissions")).order_by(teams.c.id)
        ).all()
    return [dict(row._mapping) for row in rows]


def queue_publish(engine: sa.Engine, settings: ServeSettings, sub_id: int, publish: bool = True) -> dict[str, Any]:
    """Queue (un)publishing of any team's submission, as the admin."""
    from leaderboard.serve.submissions import Refused, request_publish

    try:
        return request_publish(engine, settings, ADMIN, sub_id, None, publish=publish)
    except Refused as refused:
        raise InputError(None, refused.message) from None
