"""The evaluation server as real processes on 127.0.0.1 (uvicorn in a subprocess, stopped by its PID).

Concurrent uploads from four teams, a worker killed with SIGKILL mid-job, the server killed during an
upload, and the README's "Host a board" commands with the ``submit`` client, on SQLite and PostgreSQL.
"""

from __future__ import annotations

import os
import re
import shlex
import signal
import socket
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("fastapi", reason="the [serve] extra is not installed")
pytest.importorskip("uvicorn", reason="the [serve] extra is not installed")

from serve_support import REPO, Board, Server, free_port, make_board, serve_args  # noqa: E402

pytestmark = pytest.mark.slow


def _engine(board: Board) -> Any:
    from leaderboard.serve.db import open_database

    return open_database(board.settings.db_url)


def _rows(engine: Any, table: Any) -> list[Any]:
    import sqlalchemy as sa

    with engine.connect() as conn:
        return list(conn.execute(sa.select(table).order_by(table.c.id)).all())


def _upload(url: str, token: str, path: Path, split: str = "test") -> Any:
    import httpx

    with open(path, "rb") as handle:
        return httpx.post(
            f"{url}/api/submissions",
            headers={"Authorization": f"Bearer {token}"},
            data={"method": path.stem, "split": split},
            files={"file": (path.name, handle)},
            timeout=60,
        )


def _wait(condition: Any, timeout: float = 90, step: float = 0.05) -> Any:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(step)
    raise AssertionError("timed out waiting")


def test_twenty_concurrent_uploads_from_four_teams(tmp_path: Path, db_url: str, prepared: Path) -> None:
    """Two workers compete for the jobs: each is still taken once and scored once."""
    from leaderboard.serve.admin import create_team
    from leaderboard.serve.db import audit, jobs, submissions

    board = make_board(tmp_path, db_url, prepared)
    engine = _engine(board)
    tokens = {f"Team {i}": create_team(engine, f"Team {i}") for i in range(4)}
    server = Server(serve_args(board, "--daily-limit", "4", "--workers", "2"), tmp_path / "server.log")
    try:
        files = [
            (token, board.predictions(f"t{t}-{k}.jsonl")) for t, token in enumerate(tokens.values()) for k in range(5)
        ]
        with ThreadPoolExecutor(20) as pool:
            answers = list(pool.map(lambda pair: _upload(server.url, *pair), files))
        codes = [a.status_code for a in answers]
        assert codes.count(202) == 16 and codes.count(429) == 4, codes
        for t, token in enumerate(tokens.values()):  # exactly the limit per team, the fifth refused
            mine = [a.status_code for (tok, _), a in zip(files, answers) if tok == token]
            assert sorted(mine) == [202] * 4 + [429], (t, mine)
        _wait(lambda: all(row.state in ("done", "failed") for row in _rows(engine, submissions)))
    finally:
        server.stop()
    subs = _rows(engine, submissions)
    assert len(subs) == 16 and {row.state for row in subs} == {"done"}
    assert [row.attempts for row in _rows(engine, jobs)] == [1] * 16
    assert sorted(row.target for row in _rows(engine, audit) if row.action == "scored") == sorted(
        f"submission {row.id}" for row in subs
    )
    assert len({row.stored_name for row in subs}) == 16
    engine.dispose()


def test_a_worker_killed_mid_job_is_scored_once_after_the_lease(tmp_path: Path, db_url: str, prepared: Path) -> None:
    from leaderboard.registry import init_board
    from leaderboard.serve.admin import create_team
    from leaderboard.serve.db import audit, jobs, submissions

    board = make_board(tmp_path, db_url, prepared)
    init_board(board.settings.board, n_boot=600_000)  # a slower score: a wider window to kill the worker in
    engine = _engine(board)
    token = create_team(engine, "Lab A")
    server = Server(serve_args(board, "--no-worker"), tmp_path / "server.log")
    worker_args = [sys.executable, "-m", "llmrg_data.cli", "serve", "worker", *serve_args(board)]
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    try:
        killed = None
        for attempt in range(5):  # until one worker is caught holding its job (scoring takes about a second)
            sub = _upload(server.url, token, board.predictions(f"p{attempt}.jsonl")).json()
            worker = subprocess.Popen([*worker_args, "--lease", "2"], env=env, stderr=subprocess.DEVNULL)
            _wait(lambda sid=sub["id"]: [r for r in _rows(engine, submissions) if r.id == sid and r.state != "queued"])
            os.kill(worker.pid, signal.SIGKILL)
            worker.wait(10)
            row = next(r for r in _rows(engine, submissions) if r.id == sub["id"])
            if row.state == "scoring":
                killed = sub["id"]
                break
        assert killed is not None, "no worker was caught mid-job in 5 tries"
        job = next(j for j in _rows(engine, jobs) if j.submission_id == killed)
        assert job.state == "running" and job.attempts == 1
        # a worker that polls (not --once: the killed worker's lease of 2 s may still run when it starts)
        second = subprocess.Popen(worker_args, env=env, stderr=subprocess.DEVNULL)
        try:
            _wait(lambda: [r for r in _rows(engine, submissions) if r.id == killed and r.state == "done"])
        finally:
            second.terminate()  # by its own PID
            second.wait(30)
    finally:
        server.stop()
    job = next(j for j in _rows(engine, jobs) if j.submission_id == killed)
    assert job.state == "done" and job.attempts == 2
    assert [a.target for a in _rows(engine, audit) if a.action == "scored"].count(f"submission {killed}") == 1
    engine.dispose()


def test_the_server_killed_during_an_upload_leaves_no_submission(tmp_path: Path, db_url: str, prepared: Path) -> None:
    import httpx

    from leaderboard.serve.admin import create_team
    from leaderboard.serve.db import submissions

    board = make_board(tmp_path, db_url, prepared)
    engine = _engine(board)
    token = create_team(engine, "Lab A")
    server = Server(serve_args(board, "--no-worker"), tmp_path / "server.log")
    head = (
        b'--b\r\nContent-Disposition: form-data; name="method"\r\n\r\nCM\r\n'
        b'--b\r\nContent-Disposition: form-data; name="split"\r\n\r\ntest\r\n'
        b'--b\r\nContent-Disposition: form-data; name="file"; filename="p.jsonl"\r\n\r\n'
    )
    part = board.predictions("p.jsonl").read_bytes()[:500]
    request = (
        f"POST /api/submissions HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer {token}\r\n"
        f"Content-Type: multipart/form-data; boundary=b\r\nContent-Length: 1000000\r\n\r\n"
    ).encode()
    with socket.create_connection(("127.0.0.1", server.port)) as sock:
        sock.sendall(request + head + part)
        _wait(lambda: list(board.settings.uploads.glob(".part-*")))
        server.kill()
    assert _rows(engine, submissions) == []
    again = Server(serve_args(board, "--no-worker"), tmp_path / "server2.log")
    try:
        assert list(board.settings.uploads.iterdir()) == []  # the partial file is removed on start
        answer = httpx.get(f"{again.url}/api/submissions", headers={"Authorization": f"Bearer {token}"})
        assert answer.status_code == 200 and answer.json() == []  # the team and its token survived the kill
    finally:
        again.stop()
    assert "removed 1 partial upload" in (tmp_path / "server2.log").read_text()
    engine.dispose()


def _readme_commands() -> list[str]:
    """The three commands of the README's "Host a board" section."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    section = text.split("## Host a board", 1)[1].split("\n## ", 1)[0]
    block = section.split("```bash", 1)[1].split("```", 1)[0]
    return [line.split("  #", 1)[0].strip() for line in block.strip().splitlines() if line.strip()]


def test_the_readme_commands_host_a_board(tmp_path: Path, prepared: Path) -> None:
    import shutil

    commands = _readme_commands()
    assert [c.split()[:3] for c in commands] == [
        ["llmrg-data", "serve", "admin"],
        ["llmrg-data", "serve", "--board"],
        ["llmrg-data", "submit", "runs/cm-test.jsonl"],
    ]
    shutil.copytree(prepared, tmp_path / "prepared" / "talk2car")
    (tmp_path / "runs").mkdir()
    make_board(tmp_path / "runs", "sqlite://", prepared).predictions("cm-test.jsonl")
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""), "COLUMNS": "200"}
    llmrg = [sys.executable, "-m", "llmrg_data.cli"]

    def run(command: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            llmrg + shlex.split(command)[1:], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120
        )

    created = run(commands[0])
    assert created.returncode == 0, created.stderr
    token = created.stdout.strip().splitlines()[-1]
    assert re.fullmatch(r"[A-Za-z0-9_-]{43}", token)
    server_args = shlex.split(commands[1])[2:]
    port = str(free_port())
    process = subprocess.Popen(  # run where the README's relative paths are
        [*llmrg, "serve", *server_args, "--port", port],
        cwd=tmp_path,
        env=env,
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        import httpx

        _wait(lambda: _up(f"http://127.0.0.1:{port}", httpx), timeout=60)
        submit = commands[2].replace("http://127.0.0.1:8000", f"http://127.0.0.1:{port}").replace("TOKEN", token)
        scored = run(submit)
        assert scored.returncode == 0, scored.stderr
        assert "submission 1 queued" in scored.stdout and "predictions on talk2car test" in scored.stdout
        assert "warning(s) about withheld buckets are not shown" in scored.stderr
        (tmp_path / "runs" / "garbage.jsonl").write_text("not json\n")
        failed = run(submit.replace("runs/cm-test.jsonl", "runs/garbage.jsonl"))
        assert failed.returncode == 2 and "Traceback" not in failed.stderr
        assert "submission 2 failed: garbage.jsonl: line 1" in " ".join(failed.stderr.split())
        refused = run(submit.replace(token, "not-a-token"))
        assert refused.returncode == 2 and "Traceback" not in refused.stderr
        assert refused.stderr.strip().count("\n") == 0
        assert "the server refused it (401): missing, malformed, revoked or unknown token" in refused.stderr
        listed = run("llmrg-data serve admin list --board board")
        assert "Lab A" in listed.stdout and "submissions 2" in listed.stdout
        audit = run("llmrg-data serve admin audit --board board")
        lines = audit.stdout.strip().splitlines()  # newest first
        assert "  Lab A  submit  submission 1  from 127.0.0.1  test " in lines[-2]
        assert "  admin (cli)  create-team  Lab A" in lines[-1]
    finally:
        os.killpg(process.pid, signal.SIGINT)
        process.wait(20)


def _up(url: str, httpx: Any) -> bool:
    try:
        httpx.get(url + "/api/leaderboard", timeout=2)
        return True
    except httpx.HTTPError:
        return False


def test_serve_refuses_an_unmigrated_database_in_one_line(tmp_path: Path, cli: Any, prepared: Path) -> None:
    from leaderboard.serve.db import upgrade_database

    url = f"sqlite:///{tmp_path / 'old.db'}"
    upgrade_database(url, "0001")
    result = cli("serve", "--board", tmp_path / "board", "--data", prepared, "--db", url)
    assert result.code == 2 and result.stderr.count("\n") == 1
    assert "is at revision 0001" in result.stderr and "--upgrade-db" in result.stderr
    upgraded = cli("serve", "--board", tmp_path / "board", "--db", url, "--upgrade-db")
    assert upgraded.code == 0 and "database at revision 0002" in upgraded.stdout
    listed = cli("serve", "admin", "list", "--db", url, "--board", tmp_path / "board")
    assert listed.code == 0 and listed.stdout == ""
    made = cli("serve", "admin", "create-team", "Lab A", "--db", url, "--board", tmp_path / "board")
    assert made.code == 0
    again = cli("serve", "admin", "create-team", "Lab A", "--db", url, "--board", tmp_path / "board")
    assert again.code == 2 and "a team named 'Lab A' exists" in again.stderr
    assert cli("serve", "admin", "set-limit", "Lab A", "9", "--db", url, "--board", tmp_path / "board").code == 0
    revoked = cli("serve", "admin", "revoke-token", "Lab A", "--new", "--db", url, "--board", tmp_path / "board")
    assert revoked.code == 0 and "revoked 1 token(s)" in revoked.stdout and "new token (shown once)" in revoked.stdout
    assert "limit 9" in cli("serve", "admin", "list", "--db", url, "--board", tmp_path / "board").stdout
    missing = cli("serve", "admin", "publish", "5", "--db", url, "--board", tmp_path / "board")
    assert missing.code == 2 and "no submission 5" in missing.stderr
