"""Shared parts of the server tests: a fresh database (SQLite, or PostgreSQL from $LLMRG_TEST_POSTGRES_URL),
synthetic prepared splits with predictions, and a uvicorn server in a subprocess stopped by its PID.

PostgreSQL: the tests read ``LLMRG_TEST_POSTGRES_URL`` (a server they may create databases on; .ci/run
starts a throw-away cluster with tests/postgres_cluster.sh). Without it the PostgreSQL cases skip with a
reason, or fail where ``LLMRG_REQUIRE_POSTGRES=1`` (CI).
"""

from __future__ import annotations

import json
import os
import secrets
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parents[1]
POSTGRES_ENV = "LLMRG_TEST_POSTGRES_URL"


def postgres_admin_url() -> str:
    """The PostgreSQL server of the tests (skip, or fail in CI, when none is configured)."""
    url = os.environ.get(POSTGRES_ENV)
    if not url:
        reason = f"no PostgreSQL for the server tests: set {POSTGRES_ENV} (tests/postgres_cluster.sh starts one)"
        if os.environ.get("LLMRG_REQUIRE_POSTGRES") == "1":
            pytest.fail(reason + " -- LLMRG_REQUIRE_POSTGRES=1 says it must be there")
        pytest.skip(reason)
    return url


def fresh_database(kind: str, folder: Path) -> Iterator[str]:
    """A new empty database of ``kind`` (sqlite or postgresql); a PostgreSQL one is dropped afterwards."""
    if kind == "sqlite":
        yield f"sqlite:///{folder / 'serve.db'}"
        return
    import sqlalchemy as sa

    admin_url = postgres_admin_url()
    name = f"llmrg_test_{secrets.token_hex(6)}"
    engine = sa.create_engine(admin_url.replace("postgresql:", "postgresql+psycopg:", 1), isolation_level="AUTOCOMMIT")
    with engine.connect() as conn:
        conn.exec_driver_sql(f'CREATE DATABASE "{name}"')
    try:
        yield admin_url.rsplit("/", 1)[0] + "/" + name
    finally:
        with engine.connect() as conn:
            conn.exec_driver_sql(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
        engine.dispose()


@dataclass
class Board:
    """What a test needs: settings, the prepared splits, predictions files, tokens."""

    settings: Any
    data: Path
    rows: dict[str, list[dict[str, Any]]]
    root: Path

    def predictions(self, name: str, split: str = "test", shift_every: int = 3, drop: int = 0) -> Path:
        """A JSON Lines predictions file of ``split``: the target box, moved off on every ``shift_every``-th row."""
        path = self.root / name
        with open(path, "w", encoding="utf-8") as handle:
            for i, row in enumerate(self.rows[split][drop:]):
                box = list(row["target_box"])
                if shift_every and i % shift_every == 0:
                    box[0] += 3 * box[2] + 10
                handle.write(json.dumps({"sample_id": row["sample_id"], "box": box}) + "\n")
        return path


def prepare_splits(folder: Path) -> Path:
    """Synthetic Talk2Car val and test prepared under ``folder``; returns the prepared folder."""
    from synthetic_data import demo_talk2car

    val, _ = demo_talk2car(folder, n_frames=36, seed=1)
    return val.parent


def make_board(root: Path, db_url: str, data: Path, **settings: Any) -> Board:
    """Server settings for a board under ``root`` on ``db_url``, scoring the prepared splits in ``data``."""
    import pyarrow.parquet as pq

    from leaderboard.serve.settings import ServeSettings

    rows = {split: pq.read_table(data / f"{split}.parquet").to_pylist() for split in ("val", "test")}
    config = ServeSettings(board=root / "board", data=data, store=root / "store", db_url=db_url)
    return Board(settings=replace(config, **settings), data=data, rows=rows, root=root)


def free_port() -> int:
    """A free TCP port on 127.0.0.1."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


class Server:
    """``llmrg-data serve`` in a subprocess on 127.0.0.1 (stopped by its PID)."""

    def __init__(self, args: list[str], log: Path) -> None:
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
        self.log = log
        self._log_handle = open(log, "ab")
        self.process = subprocess.Popen(
            [sys.executable, "-m", "llmrg_data.cli", "serve", *args, "--port", str(self.port)],
            stdout=self._log_handle,
            stderr=subprocess.STDOUT,
            env=env,
            start_new_session=True,
        )
        self._wait_up()

    def _wait_up(self, timeout: float = 60) -> None:
        import httpx

        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(f"the server exited with {self.process.returncode}: {self.log.read_text()[-2000:]}")
            try:
                httpx.get(self.url + "/api/leaderboard", timeout=2)
                return
            except httpx.HTTPError:
                time.sleep(0.1)
        raise RuntimeError(f"the server did not come up: {self.log.read_text()[-2000:]}")

    def kill(self) -> None:
        """SIGKILL the server and its worker (the process group of this server only)."""
        if self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait(10)
        self._log_handle.close()

    def stop(self) -> None:
        """SIGINT (as Ctrl-C), then SIGKILL if it does not go."""
        if self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGINT)
            try:
                self.process.wait(15)
            except subprocess.TimeoutExpired:
                os.killpg(self.process.pid, signal.SIGKILL)
                self.process.wait(10)
        self._log_handle.close()


def serve_args(board: Board, *extra: str) -> list[str]:
    """The ``serve`` flags of a test board."""
    s = board.settings
    return ["--board", str(s.board), "--data", str(s.data), "--store", str(s.store), "--db", s.db_url, *extra]
