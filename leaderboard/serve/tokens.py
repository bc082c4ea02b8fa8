"""Team tokens: made once, shown once, stored as their sha256; checked the same way whatever is wrong.

token = new_token()                       # 43 URL-safe characters, shown to the admin once
token_hash(token)                         # what the ``tokens`` table keeps
team = authenticate(conn, "Bearer ...")   # the team row, or None (missing, malformed, wrong, revoked)
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
from typing import Any

import sqlalchemy as sa

from leaderboard.serve.db import teams, tokens

TOKEN_BYTES = 32


def new_token() -> str:
    """A fresh random token."""
    return secrets.token_urlsafe(TOKEN_BYTES)


def token_hash(token: str) -> str:
    """The hex sha256 of a token (the only form the database holds)."""
    return hashlib.sha256(token.encode("utf-8", "surrogatepass")).hexdigest()


def bearer(header: str | None) -> str:
    """The token of an ``Authorization: Bearer TOKEN`` header ("" when absent or malformed)."""
    scheme, _, value = (header or "").partition(" ")
    return value.strip() if scheme.lower() == "bearer" else ""


def authenticate(conn: sa.Connection, token: str) -> dict[str, Any] | None:
    """The team whose unrevoked token this is, else None.

    Every case (empty, malformed, unknown, revoked) hashes the presented text and runs the same
    indexed query, so neither the answer nor its timing tells them apart.
    """
    presented = token_hash(token)
    row = conn.execute(
        sa.select(teams, tokens.c.token_hash)
        .join(tokens, tokens.c.team_id == teams.c.id)
        .where(tokens.c.token_hash == presented, tokens.c.revoked_at.is_(None))
    ).first()
    if row is None or not token or not hmac.compare_digest(row.token_hash, presented):
        return None
    return dict(row._mapping)
