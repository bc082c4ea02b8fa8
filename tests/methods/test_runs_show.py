"""``llmrg-data runs show OUT``: identity, sessions, counts by parse and error, tokens and the most common
failure replies, at 80 columns and as JSON; a file without its meta.json, with a broken line or a repeated
sample_id is one line and exit 2; a partial last line is left out and said in one line; nothing is written."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from methods import run_method
from methods.run_report import REPLY_CHARS, run_report, shorten
from methods.scripted import OpenAITestServer, completion, request_text, write_test_data

WIDTH = 80
LONG_FAILURE = "I cannot tell which box is meant here, " * 4


def _cli(*args: object) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "COLUMNS": str(WIDTH), "TERM": "dumb", "NO_COLOR": "1"}
    env.pop("FORCE_COLOR", None)
    return subprocess.run(
        [sys.executable, "-m", "llmrg_data.cli", *map(str, args)], env=env, capture_output=True, text=True
    )


def _answer(request):
    """The truck rows get an answer, the car rows a long refusal, the person rows a reply cut short."""
    command = request_text(request).rsplit("best matching", 1)[-1]
    if "truck" in command:
        return '{"id": 2}'
    if "car" in command:
        return LONG_FAILURE
    # (named as the server names every other reply: the first reply read gives the session's served model)
    return 200, completion("The person is box", request["model"], finish_reason="length")


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("runs-show")
    data = write_test_data(folder, n_rows=6, images=False)
    out = folder / "a-rather-long-folder-name-for-this-run" / "wrapper.jsonl"
    with OpenAITestServer(_answer) as server:
        config = {"llm": {"backend": "openai", "base_url": server.base_url, "model": "served-model"}, "limit": 3}
        run_method("llm-wrapper", data, out, config)
        config["limit"] = None  # a second session writes the other three rows
        run_method("llm-wrapper", data, out, config)
    return out


def test_the_report_counts_the_whole_file(run):
    report = run_report(run)
    assert report.method == "llm-wrapper" and report.status == "complete" and report.rows == 6
    assert report.errors == {"parse_failure": 4} and report.parses == {"none": 4, "json": 2}
    assert report.finish_reasons == {"stop": 4, "length": 2} and report.truncated == 2 and report.content_null == 0
    assert report.identity["llm"]["name"] == "served-model" and report.identity["llm"]["served_model"] == "served-model"
    assert report.failure_replies[0] == {"reply": shorten(LONG_FAILURE), "rows": 2, "errors": {"parse_failure": 2}}
    assert len(report.failure_replies[0]["reply"]) == REPLY_CHARS and report.failure_replies[1]["rows"] == 2
    # each session is listed in the metadata, with this session's own rows and what it sent
    assert report.sessions_count == 2 and report.sessions_recorded
    assert [s["rows_written"] for s in report.sessions] == [3, 3]
    assert all(s["sent"]["llm"]["structured_output"] for s in report.sessions)


def test_sessions_listed_in_the_metadata_are_each_shown_and_their_tokens_summed(run, tmp_path):
    out = tmp_path / "run.jsonl"
    out.write_bytes(run.read_bytes())
    meta = json.loads(run.with_suffix(".meta.json").read_text())
    session = {"identity": {"llm": {"model": "served-model", "system_fingerprint": "fp-1"}}, "sent": {}}
    meta["sessions"] = [
        {
            **session,
            "started": "a",
            "ended": "b",
            "rows_written": 3,
            "tokens": {"llm": {"prompt": 10, "completion": 2}},
        },
        {
            **session,
            "started": "c",
            "ended": None,
            "rows_written": 3,
            "tokens": {"llm": {"prompt": 5, "completion": 1}},
        },
    ]
    out.with_suffix(".meta.json").write_text(json.dumps(meta))
    report = run_report(out)
    assert report.sessions_recorded and report.sessions_count == 2
    assert [s["rows_written"] for s in report.sessions] == [3, 3] and report.sessions[1]["ended"] is None
    assert report.tokens == {"llm": {"prompt": 15, "completion": 3}}
    assert report.identity == {"llm": {"model": "served-model", "system_fingerprint": "fp-1"}}
    result = _cli("runs", "show", out)
    assert result.returncode == 0, result.stderr
    assert "c to killed, 3 rows" in result.stdout and "fp-1" in result.stdout


def test_runs_show_prints_at_80_columns(run):
    result = _cli("runs", "show", run)
    assert result.returncode == 0, result.stderr
    text = result.stdout
    assert "…" not in text, text
    paths = (str(run), str(run.with_suffix(".meta.json")))  # printed whole on their own lines
    for line in text.splitlines():
        assert len(line) <= WIDTH or any(p in line for p in paths), f"{len(line)} columns: {line!r}"
    assert str(run) in text and str(run.with_suffix(".meta.json")) in text
    for piece in ("run llm-wrapper", "sessions", "parse", "none 4, json 2", "parse_failure 4", "truncated 2"):
        assert piece in text, (piece, text)
    assert shorten(LONG_FAILURE) in text and "The person is box" in text


def test_runs_show_json_is_the_same_report(run):
    result = _cli("runs", "show", run, "--json")
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout) == run_report(run).to_dict()


def test_bad_input_is_one_line_and_exit_2(run, tmp_path):
    lonely = tmp_path / "lonely.jsonl"
    lonely.write_bytes(run.read_bytes())
    broken = tmp_path / "broken.jsonl"
    broken.write_text(run.read_text().replace("\n", "\n{oops\n", 1))
    (tmp_path / "broken.meta.json").write_text(run.with_suffix(".meta.json").read_text())
    bad_meta = tmp_path / "bad-meta.jsonl"
    bad_meta.write_bytes(run.read_bytes())
    (tmp_path / "bad-meta.meta.json").write_text("[1, 2]")
    for path, message in (
        (lonely, "has no run metadata lonely.meta.json"),
        (broken, "line 2: not valid JSON"),
        (bad_meta, "run metadata must be a JSON object, got list"),
        (tmp_path / "absent.jsonl", "predictions file not found"),
    ):
        result = _cli("runs", "show", path)
        assert result.returncode == 2 and result.stdout == "", (path, result.stdout, result.stderr)
        assert len(result.stderr.strip().splitlines()) == 1 and message in result.stderr, result.stderr
        assert "Traceback" not in result.stderr


def test_a_partial_last_line_is_left_out_and_said_in_one_line_and_nothing_is_written(run, tmp_path):
    out = tmp_path / "live.jsonl"
    out.write_bytes(run.read_bytes() + b'{"sample_id": "s0')  # a run in progress, or killed mid-write
    meta = tmp_path / "live.meta.json"
    meta.write_bytes(run.with_suffix(".meta.json").read_bytes())
    written = (out.read_bytes(), meta.read_bytes())
    note = "1 partial last line (a run in progress, or killed mid-write: resuming cuts it)"
    result = _cli("runs", "show", out)
    assert result.returncode == 0, result.stderr
    assert [line for line in result.stdout.splitlines() if "partial last line" in line] == [note], result.stdout
    assert "6 of 6 rows" in result.stdout  # the six whole rows, not the partial one
    as_json = _cli("runs", "show", out, "--json")
    assert as_json.returncode == 0, as_json.stderr
    report = json.loads(as_json.stdout)
    assert report["partial_lines"] == 1 and report["rows"] == 6 and note in as_json.stderr
    assert (out.read_bytes(), meta.read_bytes()) == written  # runs show only reads
    assert "partial last line" not in _cli("runs", "show", run).stdout and run_report(run).partial_lines == 0


def test_a_repeated_sample_id_is_refused(run, tmp_path):
    out = tmp_path / "twice.jsonl"
    first = run.read_text().splitlines(keepends=True)[0]
    out.write_text(run.read_text() + first)
    (tmp_path / "twice.meta.json").write_text(run.with_suffix(".meta.json").read_text())
    result = _cli("runs", "show", out)
    assert result.returncode == 2 and result.stdout == "", result.stdout
    assert f"{out}: line 7: sample_id " in result.stderr and "appears twice" in result.stderr, result.stderr


def test_metadata_written_before_sessions_were_listed_shows_one_session_and_says_so(run, tmp_path):
    out = tmp_path / "old.jsonl"
    out.write_bytes(run.read_bytes())
    meta = json.loads(run.with_suffix(".meta.json").read_text())
    meta["sessions"] = 2  # metadata of a version that counted sessions
    out.with_suffix(".meta.json").write_text(json.dumps(meta))
    report = run_report(out)
    assert report.sessions_count == 2 and not report.sessions_recorded and len(report.sessions) == 1
    assert report.identity["llm"]["model"] == "served-model"  # from the top-level backend record
