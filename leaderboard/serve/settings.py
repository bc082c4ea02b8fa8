"""The server's settings, every one a ``llmrg-data serve`` flag with its default (docs/serving.md)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

MIB = 1 << 20


@dataclass(frozen=True)
class ServeSettings:
    """Where the board, the prepared data and the server's own files are, and the limits.

    ``store`` holds the uploads and the built page (default ``BOARD/.serve``); ``db_url`` the
    database (default ``sqlite:///STORE/serve.db``). ``hidden`` names the splits whose labels
    only the worker reads: their results are aggregates only, breakdown buckets with at least
    ``min_bucket`` samples.
    """

    board: Path
    data: Path
    store: Path
    db_url: str
    hidden: tuple[str, ...] = ("test",)
    max_upload_bytes: int = 100 * MIB
    daily_limit: int = 5  # submissions per team per split per UTC day (a team's own: admin set-limit)
    min_bucket: int = 20
    lease_seconds: float = 120.0
    auth_failures: int = 10  # failed authentications per client address ...
    auth_window_seconds: float = 60.0  # ... within this window, then 429
    team_jobs: int = 1  # jobs of one team scored at the same time
    team_publish: bool = True  # teams may publish their own done submissions (the admin always may)

    @property
    def uploads(self) -> Path:
        """Accepted predictions files (named by their sha256, never by the client's name)."""
        return self.store / "uploads"

    @property
    def site(self) -> Path:
        """The board's built page (``leaderboard build`` output), served at ``/``."""
        return self.store / "site"


def default_store(board: Path) -> Path:
    """``BOARD/.serve``."""
    return board / ".serve"


def default_db_url(store: Path) -> str:
    """``sqlite:///STORE/serve.db`` (an absolute path)."""
    return f"sqlite:///{(store / 'serve.db').resolve()}"
