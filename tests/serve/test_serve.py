"""The evaluation server in-process (FastAPI's TestClient), on SQLite and on PostgreSQL.

Uploads, scoring by the worker, results of hidden splits, tokens, limits, bad files, publishing,
escaping, leases, migrations and a restart on the same database. The tests with real sockets and
processes (concurrent uploads, killed workers and servers, the CLI) are in test_serve_processes.py.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("fastapi", reason="the [serve] extra is not installed")
pytest.importorskip("sqlalchemy", reason="the [serve] extra is not installed")

from serve_support import Board, make_board  # noqa: E402

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

NAME = "<script>alert(1)</script> & $\\frac{a}{b}$_%#"


@pytest.fixture
def board(tmp_path: Path, db_url: str, prepared: Path) -> Board:
    return make_board(tmp_path, db_url, prepared, min_bucket=5, daily_limit=3, auth_failures=5)


class Env:
    """An app on a board, its engine, and helpers to submit and to run the worker."""

    def __init__(self, board: Board) -> None:
        from leaderboard.serve.app import create_app
        from leaderboard.serve.db import open_database

        self.board = board
        self.settings = board.settings
        self.engine = open_database(self.settings.db_url)
        self.app = create_app(self.settings, self.engine)
        self.client = TestClient(self.app)

    def team(self, name: str, admin: bool = False) -> str:
        from leaderboard.serve.admin import create_team

        return create_team(self.engine, name, is_admin=admin)

    def upload(self, token: str, path: Path, split: str = "test", method: str = "CM", name: str | None = None) -> Any:
        return self.client.post(
            "/api/submissions",
            headers={"Authorization": f"Bearer {token}"},
            data={"method": method, "split": split},
            files={"file": (name or path.name, path.read_bytes())},
        )

    def get(self, token: str, url: str) -> Any:
        return self.client.get(url, headers={"Authorization": f"Bearer {token}"})

    def work(self) -> int:
        from leaderboard.serve.worker import run_worker

        return run_worker(self.settings, self.engine, worker="test-worker", once=True)

    def rows(self, table: Any) -> list[Any]:
        import sqlalchemy as sa

        with self.engine.connect() as conn:
            return list(conn.execute(sa.select(table)).all())


@pytest.fixture
def env(board: Board) -> Env:
    made = Env(board)
    yield made
    made.engine.dispose()


def test_upload_is_scored_publish_puts_it_on_the_page(env: Env) -> None:
    from leaderboard.board import load_board
    from leaderboard.evaluator_calls import score

    token = env.team("Lab A")
    pred = env.board.predictions("cm.jsonl", "val")
    answer = env.upload(token, pred, split="val")
    assert answer.status_code == 202, answer.text
    sub = answer.json()
    assert sub["state"] == "queued" and sub["result"] is None
    assert env.work() == 1
    done = env.get(token, f"/api/submissions/{sub['id']}").json()
    assert done["state"] == "done", done
    expected = score(pred, env.board.data / "val.parquet", load_board(env.settings.board).config)
    assert done["result"]["acc@0.5"] == expected["acc@0.5"] and done["result"]["hits"] == expected["hits"]
    assert done["result"]["hidden_split"] is False
    assert str(env.settings.store) not in json.dumps(done)  # no server path, not even the upload's stored name
    published = env.client.post(f"/api/submissions/{sub['id']}/publish", headers={"Authorization": f"Bearer {token}"})
    assert published.status_code == 202 and published.json()["publish_job"] == "publish queued"
    assert env.work() == 1
    again = env.get(token, f"/api/submissions/{sub['id']}").json()
    assert again["published"] and again["entry_id"] == f"cm-s{sub['id']}"
    board_json = env.client.get("/api/leaderboard").json()
    rows = [row for split in board_json["splits"] for row in split["rows"]]
    assert [row["name"] for row in rows] == ["CM"] and rows[0]["acc@0.5"] == pytest.approx(100 * expected["acc@0.5"])
    assert set(board_json) == set(json.loads((env.settings.site / "leaderboard.json").read_text()))
    page = env.client.get("/")
    assert page.status_code == 200 and "CM" in page.text and "Content-Security-Policy" in page.text
    # publishing twice queues nothing and the board has one entry
    env.client.post(f"/api/submissions/{sub['id']}/publish", headers={"Authorization": f"Bearer {token}"})
    assert env.work() == 0
    assert [e.id for e in load_board(env.settings.board).entries] == [f"cm-s{sub['id']}"]


def test_a_hidden_split_gives_aggregates_only(env: Env) -> None:
    token = env.team("Lab A")
    sub = env.upload(token, env.board.predictions("cm.jsonl", "test")).json()
    env.work()
    result = env.get(token, f"/api/submissions/{sub['id']}").json()["result"]
    assert result["hidden_split"] is True
    sizes = [b["n"] for buckets in result["breakdowns"].values() for b in buckets.values()]
    assert sizes and min(sizes) >= env.settings.min_bucket
    assert result["withheld_buckets"]["count"] > 0  # the synthetic split has small buckets
    from leaderboard.serve.db import submissions

    full = json.loads(env.rows(submissions)[0].result_json)  # what the server keeps to itself
    withheld = [f"{d}/{b}" for d, bs in full["breakdowns"].items() for b in bs if b not in result["breakdowns"][d]]
    assert len(withheld) == result["withheld_buckets"]["count"]
    assert any(name in warning for warning in full["warnings"] for name in withheld)  # the scorer names them ...
    assert not any(
        name in warning for warning in result["warnings"] for name in withheld
    )  # ... the team does not see it
    text = json.dumps(result)
    for leak in ("per_sample", "target_box", '"iou"', str(env.board.data), "predictions_file", "data_file"):
        assert leak not in text
    # the data folder and the board folder are never served
    for url in ("/test.parquet", "/talk2car/test.parquet", "/data/test.parquet", "/board.json", "/../board.json"):
        assert env.client.get(url).status_code == 404


def test_every_bad_token_is_the_same_401(env: Env) -> None:
    from leaderboard.serve.admin import revoke_tokens

    token = env.team("Lab A")
    revoke_tokens(env.engine, "Lab A")
    answers = [
        env.client.get("/api/submissions"),
        env.client.get("/api/submissions", headers={"Authorization": "Basic abc"}),
        env.client.get("/api/submissions", headers={"Authorization": "Bearer"}),
        env.client.get("/api/submissions", headers={"Authorization": "Bearer " + "x" * 43}),
        env.get(token, "/api/submissions"),  # revoked
    ]
    assert {a.status_code for a in answers} == {401}
    assert len({a.text for a in answers}) == 1
    assert {a.headers["www-authenticate"] for a in answers} == {"Bearer"}


def test_failed_authentications_are_rate_limited_per_address(env: Env) -> None:
    good = env.team("Lab A")
    for _ in range(env.settings.auth_failures):
        assert env.get("wrong", "/api/submissions").status_code == 401
    limited = env.get(good, "/api/submissions")  # even a good token, from that address, waits
    assert limited.status_code == 429 and int(limited.headers["retry-after"]) >= 1
    assert "too many failed authentications" in limited.json()["detail"]


def test_another_teams_submission_is_404(env: Env) -> None:
    a, b = env.team("Lab A"), env.team("Lab B")
    sub = env.upload(a, env.board.predictions("cm.jsonl")).json()
    for url in (f"/api/submissions/{sub['id']}", "/api/submissions/999999"):
        answer = env.get(b, url)
        assert answer.status_code == 404
    assert (
        env.client.post(f"/api/submissions/{sub['id']}/publish", headers={"Authorization": f"Bearer {b}"}).status_code
        == 404
    )
    assert env.get(b, "/api/submissions/99999999999999999999").status_code == 422  # no database overflow (500)
    assert env.get(b, "/api/submissions").json() == []
    assert [s["id"] for s in env.get(a, "/api/submissions").json()] == [sub["id"]]


def test_an_admin_only_board_refuses_a_teams_publish_and_the_admin_publishes(env: Env) -> None:
    from dataclasses import replace

    from leaderboard.serve.app import create_app

    client = TestClient(create_app(replace(env.settings, team_publish=False), env.engine))
    team, admin = env.team("Lab A"), env.team("Organisers", admin=True)
    sub = env.upload(team, env.board.predictions("cm.jsonl", "val"), split="val").json()
    early = client.post(f"/api/submissions/{sub['id']}/publish", headers={"Authorization": f"Bearer {admin}"})
    assert early.status_code == 409 and "is queued" in early.json()["detail"]
    env.work()
    refused = client.post(f"/api/submissions/{sub['id']}/publish", headers={"Authorization": f"Bearer {team}"})
    assert refused.status_code == 403 and refused.json()["detail"] == "on this board only the admin publishes"
    listed = client.get("/api/submissions", headers={"Authorization": f"Bearer {admin}"}).json()
    assert [(s["id"], s["team"]) for s in listed] == [(sub["id"], "Lab A")]  # the admin sees every team's
    done = client.post(f"/api/submissions/{sub['id']}/publish", headers={"Authorization": f"Bearer {admin}"})
    assert done.status_code == 202 and done.json()["publish_job"] == "publish queued"
    env.work()
    assert env.get(team, f"/api/submissions/{sub['id']}").json()["published"]
    from leaderboard.serve.admin import queue_publish

    assert queue_publish(env.engine, env.settings, sub["id"], publish=False)["publish_job"] == "unpublish queued"
    env.work()
    assert not env.get(team, f"/api/submissions/{sub['id']}").json()["published"]
    assert client.get("/api/leaderboard").json()["splits"] == []
    from leaderboard.serve.db import audit

    actions = [(a.actor, a.action) for a in env.rows(audit)]
    assert ("Organisers", "publish") in actions and ("admin (cli)", "unpublish") in actions


def test_daily_limit_is_429_with_retry_after_and_failed_ones_do_not_count(env: Env) -> None:
    token = env.team("Lab A")
    garbage = env.board.root / "garbage.jsonl"
    garbage.write_text("this is not json\n")
    assert env.upload(token, garbage).status_code == 202
    env.work()  # failed: it does not count
    for i in range(env.settings.daily_limit):
        assert env.upload(token, env.board.predictions(f"p{i}.jsonl")).status_code == 202
    refused = env.upload(token, env.board.predictions("one-more.jsonl"))
    assert refused.status_code == 429
    assert 1 <= int(refused.headers["retry-after"]) <= 86400
    assert "submission(s) on test today" in refused.json()["detail"]
    assert env.upload(token, env.board.predictions("val.jsonl", "val"), split="val").status_code == 202  # per split
    stored = sorted(p.name for p in env.settings.uploads.iterdir())
    assert len(stored) == env.settings.daily_limit + 2  # the refused file was not kept
    from leaderboard.serve.admin import set_limit

    set_limit(env.engine, "Lab A", 10)
    assert env.upload(token, env.board.predictions("after.jsonl")).status_code == 202


def test_oversize_upload_is_413_and_nothing_is_kept(env: Env, tmp_path: Path) -> None:
    from dataclasses import replace

    from leaderboard.serve.app import create_app

    small = replace(env.settings, max_upload_bytes=1000)
    client = TestClient(create_app(small, env.engine))
    token = env.team("Lab A")
    big = env.board.predictions("big.jsonl")
    assert big.stat().st_size > 1000
    answer = client.post(
        "/api/submissions",
        headers={"Authorization": f"Bearer {token}"},
        data={"method": "CM", "split": "test"},
        files={"file": (big.name, big.read_bytes())},
    )
    assert answer.status_code == 413 and "1000 bytes" in answer.json()["detail"]
    # streamed without a Content-Length: refused while reading, the part file removed
    body = (
        b'--b\r\nContent-Disposition: form-data; name="method"\r\n\r\nCM\r\n'
        b'--b\r\nContent-Disposition: form-data; name="split"\r\n\r\ntest\r\n'
        b'--b\r\nContent-Disposition: form-data; name="file"; filename="big.jsonl"\r\n\r\n'
        + big.read_bytes()
        + b"\r\n--b--\r\n"
    )

    def chunks():
        for start in range(0, len(body), 256):
            yield body[start : start + 256]

    streamed = client.post(
        "/api/submissions",
        headers={"Authorization": f"Bearer {token}", "Content-Type": "multipart/form-data; boundary=b"},
        content=chunks(),
    )
    assert streamed.status_code == 413
    assert list(small.uploads.iterdir()) == []
    assert env.rows(__import__("leaderboard.serve.db", fromlist=["submissions"]).submissions) == []


@pytest.mark.parametrize(
    ("name", "content", "expected"),
    [
        ("truncated.jsonl", None, "line"),
        ("garbage.csv", b"\x00\x01\x02 not a csv at all", None),
        ("garbage.parquet", b"PAR1 certainly not parquet", None),
        ("val-for-test.jsonl", "val", "wrong split?"),
    ],
)
def test_a_bad_file_fails_with_the_scorers_line(env: Env, name: str, content: Any, expected: str | None) -> None:
    from leaderboard.board import load_board
    from leaderboard.evaluator_calls import score
    from llmrg_data.errors import InputError

    token = env.team("Lab A")
    if content == "val":
        path = env.board.predictions(name, "val")  # predictions of the wrong split
    elif content is None:
        path = env.board.predictions(name)
        path.write_bytes(path.read_bytes()[:-40])  # cut inside the last record
    else:
        path = env.board.root / name
        path.write_bytes(content)
    sub = env.upload(token, path).json()
    env.work()
    failed = env.get(token, f"/api/submissions/{sub['id']}").json()
    assert failed["state"] == "failed" and failed["result"] is None
    with pytest.raises(InputError) as raised:
        score(path, env.board.data / "test.parquet", load_board(env.settings.board).config)
    scorer_message = raised.value.message
    assert scorer_message.replace(str(env.board.data) + "/", "") in failed["error"]
    assert failed["error"].startswith(name)  # named by the team's file name, not the server's path
    assert "Traceback" not in failed["error"] and str(env.settings.store) not in failed["error"]
    assert "\n" not in failed["error"]
    if expected:
        assert expected in failed["error"]


def test_an_empty_file_and_bad_fields_are_refused_at_upload(env: Env) -> None:
    token = env.team("Lab A")
    empty = env.board.root / "empty.jsonl"
    empty.write_bytes(b"")
    pred = env.board.predictions("cm.jsonl")
    cases = [
        (env.upload(token, empty), 400, "is empty"),
        (env.upload(token, pred, split="train"), 400, "unknown split 'train' (this server scores: test, val)"),
        (env.upload(token, pred, method="  "), 400, "'method'"),
        (env.upload(token, pred, name="notes.txt"), 400, "must end in .jsonl"),
        (env.client.post("/api/submissions", headers={"Authorization": f"Bearer {token}"}, json={}), 415, "multipart"),
        (
            env.client.post(
                "/api/submissions",
                headers={"Authorization": f"Bearer {token}", "Content-Type": "multipart/form-data; boundary=b"},
                content=b'--b\r\nContent-Disposition: form-data; name="file"; filename="x.jsonl"\r\n\r\n{}',
            ),
            400,
            "truncated",
        ),
        (
            env.client.post(
                "/api/submissions",
                headers={"Authorization": f"Bearer {token}", "Content-Type": "multipart/form-data; boundary=b"},
                content=b"this is no multipart body at all",
            ),
            400,
            "malformed multipart body",
        ),
    ]
    for answer, status, words in cases:
        assert answer.status_code == status, answer.text
        assert words in answer.json()["detail"]
    assert list(env.settings.uploads.iterdir()) == []


@pytest.mark.parametrize("name", ["../../etc/passwd.jsonl", "..\\up.jsonl", "a\x00b.jsonl", "sub/dir.jsonl", ".."])
def test_a_file_name_with_a_path_or_nul_is_refused(env: Env, name: str) -> None:
    token = env.team("Lab A")
    pred = env.board.predictions("cm.jsonl")
    body = (
        b'--b\r\nContent-Disposition: form-data; name="method"\r\n\r\nCM\r\n'
        b'--b\r\nContent-Disposition: form-data; name="split"\r\n\r\ntest\r\n'
        b'--b\r\nContent-Disposition: form-data; name="file"; filename="'
        + name.encode()
        + b'"\r\n\r\n'
        + pred.read_bytes()
        + b"\r\n--b--\r\n"
    )
    answer = env.client.post(
        "/api/submissions",
        headers={"Authorization": f"Bearer {token}", "Content-Type": "multipart/form-data; boundary=b"},
        content=body,
    )
    assert answer.status_code == 400, answer.text
    assert "file name" in answer.json()["detail"]
    assert list(env.settings.uploads.iterdir()) == []
    assert not (env.settings.store.parent / "etc").exists()


def test_html_and_latex_metacharacters_are_escaped_everywhere(env: Env) -> None:
    token = env.team(NAME)
    sub = env.upload(token, env.board.predictions("x.jsonl", "val"), split="val", method=NAME).json()
    assert sub["method"] == NAME and sub["team"] == NAME  # the API returns the text as given (JSON)
    env.work()
    env.client.post(f"/api/submissions/{sub['id']}/publish", headers={"Authorization": f"Bearer {token}"})
    env.work()
    page = env.client.get("/").text
    assert "<script>alert(1)</script>" not in page and "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    tex = (env.settings.site / "tables.tex").read_text().replace("\\allowbreak{}", "")  # line-break points
    assert "\\textless{}script\\textgreater{}" in tex and "\\_\\%\\#" in tex
    env.client.cookies.set("llmrg_token", token)
    form = env.client.get("/submit")
    assert form.status_code == 200
    assert "<script>alert(1)</script>" not in form.text and "&lt;script&gt;" in form.text
    assert "script-src" not in form.headers["content-security-policy"]  # no script is allowed on the form page


def test_a_job_of_a_dead_worker_is_taken_again_after_the_lease_and_scored_once(env: Env) -> None:
    import time

    from leaderboard.serve.db import audit, jobs
    from leaderboard.serve.queue import claim

    token = env.team("Lab A")
    sub = env.upload(token, env.board.predictions("cm.jsonl")).json()
    dead = claim(env.engine, worker="dead-worker", lease=0.5)  # took the job, then died
    assert dead is not None
    assert env.work() == 0  # its lease still runs: nothing to take
    time.sleep(0.6)
    assert env.work() == 1
    from leaderboard.serve.db import begin
    from leaderboard.serve.queue import finish

    with begin(env.engine) as conn:
        assert not finish(conn, dead)  # the dead worker's late finish is refused
    job = env.rows(jobs)[0]
    assert job.state == "done" and job.attempts == 2 and job.worker == "test-worker"
    assert [a.action for a in env.rows(audit)].count("scored") == 1
    assert env.get(token, f"/api/submissions/{sub['id']}").json()["state"] == "done"


def test_one_job_at_a_time_per_team(env: Env) -> None:
    from leaderboard.serve.queue import claim

    a, b = env.team("Lab A"), env.team("Lab B")
    env.upload(a, env.board.predictions("a1.jsonl"))
    env.upload(a, env.board.predictions("a2.jsonl"))
    env.upload(b, env.board.predictions("b1.jsonl"))
    first = claim(env.engine, "w1", lease=60)
    second = claim(env.engine, "w2", lease=60)
    assert first is not None and second is not None
    assert {first.team_id, second.team_id} == {1, 2}  # the second worker skipped Lab A's next job
    assert claim(env.engine, "w3", lease=60) is None


def test_a_restart_on_the_same_database_keeps_everything(env: Env) -> None:
    token = env.team("Lab A")
    sub = env.upload(token, env.board.predictions("cm.jsonl")).json()
    env.work()
    env.engine.dispose()
    again = Env(env.board)
    try:
        listed = again.get(token, "/api/submissions").json()
        assert [s["id"] for s in listed] == [sub["id"]] and listed[0]["state"] == "done"
        assert listed[0]["result"]["n"] == len(env.board.rows["test"])
    finally:
        again.engine.dispose()


def test_the_form_signs_in_uploads_and_checks_csrf(env: Env) -> None:
    token = env.team("Lab A")
    first = env.client.get("/submit")
    assert first.status_code == 200 and 'name="token"' in first.text
    csrf = env.client.cookies.get("llmrg_csrf")
    cookie_header = first.headers["set-cookie"].lower()
    assert "httponly" in cookie_header and "samesite=strict" in cookie_header
    assert (
        env.client.post("/submit/login", data={"token": token, "csrf": "forged"}, follow_redirects=False).status_code
        == 303
    )
    assert env.client.cookies.get("llmrg_token") is None  # a forged CSRF token signs nobody in
    signed = env.client.post("/submit/login", data={"token": token, "csrf": csrf}, follow_redirects=False)
    assert signed.status_code == 303 and "httponly" in signed.headers["set-cookie"].lower()
    assert "samesite=strict" in signed.headers["set-cookie"].lower()
    pred = env.board.predictions("form.jsonl")
    forged = env.client.post(
        "/submit/upload",
        data={"csrf": "forged", "method": "Form", "split": "test"},
        files={"file": (pred.name, pred.read_bytes())},
    )
    assert "CSRF check failed" in forged.text and env.get(token, "/api/submissions").json() == []
    ok = env.client.post(
        "/submit/upload",
        data={"csrf": csrf, "method": "Form", "split": "test"},
        files={"file": (pred.name, pred.read_bytes())},
    )
    assert "submission 1 queued" in ok.text and 'http-equiv="refresh"' in ok.text
    env.work()
    assert '<td class="state done">done</td>' in env.client.get("/submit").text


def test_the_database_must_be_migrated_first(tmp_path: Path, db_url: str) -> None:
    from leaderboard.serve.db import head_revision, open_database, upgrade_database
    from llmrg_data.errors import InputError

    assert upgrade_database(db_url, "0001") == "0001"
    with pytest.raises(InputError) as raised:
        open_database(db_url)
    line = raised.value.line()
    assert "is at revision 0001, not" in line and "llmrg-data serve --db URL --upgrade-db" in line
    assert upgrade_database(db_url) == head_revision()
    open_database(db_url).dispose()
