"""The limits: submissions per team per split per UTC day, and failed authentications per client address.

used = submissions_today(conn, team_id, "test", now)     # failed ones do not count
seconds_to_midnight(now)                                 # the Retry-After of a 429
failures = AuthFailures(limit=10, window=60)
failures.retry_after(address, now)                       # None, or seconds until it may try again
failures.record(address, now)
"""

from __future__ import annotations

import datetime as dt
import math
from collections import deque

import sqlalchemy as sa

from leaderboard.serve.db import submissions


def day_start(now: float) -> float:
    """The epoch seconds of the UTC midnight that began the day of ``now``."""
    day = dt.datetime.fromtimestamp(now, dt.timezone.utc).date()
    return dt.datetime(day.year, day.month, day.day, tzinfo=dt.timezone.utc).timestamp()


def seconds_to_midnight(now: float) -> int:
    """Whole seconds until the next UTC midnight (at least 1)."""
    return max(1, math.ceil(day_start(now) + 86400 - now))


def submissions_today(conn: sa.Connection, team_id: int, split: str, now: float) -> int:
    """The team's submissions on ``split`` since UTC midnight that count against its limit (not failed ones)."""
    return int(
        conn.execute(
            sa.select(sa.func.count())
            .select_from(submissions)
            .where(
                submissions.c.team_id == team_id,
                submissions.c.split == split,
                submissions.c.created_at >= day_start(now),
                submissions.c.state != "failed",
            )
        ).scalar_one()
    )


class AuthFailures:
    """Failed authentications per client address in a sliding window (kept in the server process)."""

    def __init__(self, limit: int, window: float) -> None:
        self.limit = limit
        self.window = window
        self._seen: dict[str, deque[float]] = {}

    def _recent(self, address: str, now: float) -> deque[float]:
        times = self._seen.setdefault(address, deque())
        while times and times[0] <= now - self.window:
            times.popleft()
        if not times:
            del self._seen[address]
        return times

    def retry_after(self, address: str, now: float) -> int | None:
        """Seconds until ``address`` may try again, or None when it is below the limit."""
        times = self._recent(address, now)
        if len(times) < self.limit:
            return None
        return max(1, math.ceil(times[0] + self.window - now))

    def record(self, address: str, now: float) -> None:
        """Count one failed authentication from ``address``."""
        self._recent(address, now)
        self._seen.setdefault(address, deque()).append(now)
