"""What a run says and records: failed rows, echoes and downgrades said plainly, exit status, a
config change named key by key, candidates refused before work, Ctrl-C, per-row and meta records,
cache keys that tell checkpoints apart."""

from __future__ import annotations

import json
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow as pa
import pytest
from run_args import llm_wrapper_args
from typer.testing import CliRunner

from llmrg_data.cli.main import app
from llmrg_data.errors import InputError
from llmrg_data.schema import read_table, write_table
from methods import run_method
from methods.identity import role_identity
from methods.scripted import OpenAITestServer, ScriptedChat, ScriptedDetector, request_text, write_test_data


def _lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def _run_cli(data: Path, out: Path, url: str, *extra: str):
    return CliRunner().invoke(app, [*llm_wrapper_args(data, out, url, "m"), "--quiet", *extra])


def test_a_run_where_every_row_failed_says_so_and_exits_1(tmp_path):
    data = write_test_data(tmp_path, n_rows=6, images=False)
    out = tmp_path / "w.jsonl"
    with OpenAITestServer(lambda request: "I am not sure which one.") as server:
        result = _run_cli(data, out, server.base_url)
    assert result.exit_code == 1, result.output
    assert "attention: every row failed (6 of 6): parse_failure 6" in result.output
    assert "attention: most rows fell back to the declared fallback: 6 of 6" in result.output
    meta = json.loads(out.with_suffix(".meta.json").read_text())
    assert meta["summary"]["failed_rows"] == 6 and meta["summary"]["alerts"][0].startswith("every row failed")


def test_echoes_are_counted_apart_and_some_failed_rows_are_said(tmp_path):
    data = write_test_data(tmp_path, n_rows=6, images=False)
    out = tmp_path / "w.jsonl"

    def half_echo(request):  # rows about the truck get an answer, the others the prompt back
        text = request_text(request)
        return '{"id": 2}' if "truck" in text.split("best matching")[-1] else text + '\n{"id": 0}'

    with OpenAITestServer(half_echo) as server:
        result = _run_cli(data, out, server.base_url)
    assert result.exit_code == 0, result.output
    rows = _lines(out)
    errors = [r.get("error") for r in rows]
    assert errors.count("echo") == 4 and errors.count(None) == 2
    assert "attention: 4 of 6 rows failed: echo 4" in result.output
    assert "most rows were echoes of the prompt" in result.output
    assert all(r["raw_output"] for r in rows)  # the raw reply is kept, so the rule can change later
    assert {r["parse"] for r in rows} == {"json", "none"}


def test_structured_output_refused_by_the_server_is_recorded_and_said(tmp_path):
    """llm-rg's extraction asks for a JSON schema; a llama.cpp-style 500 downgrades it for the run."""
    data = write_test_data(tmp_path, n_rows=4, images=True)

    def server_answer(request):
        if "response_format" in request:
            return 500, {"error": {"message": "Failed to parse grammar from json_schema"}}
        text = request_text(request)
        if "List the objects the command names" in text:  # the command's last word: "park behind the truck"
            kind = text.rsplit('"', 2)[-2].split()[-1]
            return "Reasoning: one object.\n" + json.dumps({"objects": [{"type": kind, "attributes": []}]})
        return 'Object 0 is the truck.\n{"id": 0}'

    out = tmp_path / "rg.jsonl"
    config = {
        "llm": {"backend": "openai", "base_url": "", "model": "served"},
        "options": {"candidates": "detector", "captions": "none"},
    }
    with OpenAITestServer(server_answer) as server:
        config["llm"]["base_url"] = server.base_url
        summary = run_method("llm-rg", data, out, config, backends={"detector": ScriptedDetector()})
        schema_requests = [r for r in server.requests if "response_format" in r]
    assert summary.failed_rows == 0 and len(schema_requests) >= 1
    assert list(summary.downgrades) == ["llm"] and "HTTP 500" in summary.downgrades["llm"]
    assert any("structured output refused" in line for line in summary.alerts())
    meta = json.loads(out.with_suffix(".meta.json").read_text())
    assert meta["structured_output"] == {"llm": "downgraded"}  # what was sent, not the mode now in use
    flagged = [r["sample_id"] for r in _lines(out) if r["extraction"].get("downgraded")]
    assert len(flagged) == 1  # the one call whose refusal turned the schema off (concurrent: any row)
    downgraded_at = meta["sent"]["llm"]["downgraded_at"]
    assert downgraded_at["sample_id"] == flagged[0] and downgraded_at["step"] == "extraction"
    assert meta["sent"]["llm"]["schema_requests"] >= 1 and meta["sent"]["llm"]["plain_requests"] >= 4
    assert meta["backends"]["llm"]["downgrade"]["status"] == 500
    assert meta["backends"]["llm"]["tokens"]["prompt"] > 0 and summary.tokens["llm"]["completion"] > 0
    rows = _lines(out)
    assert [r["categories"] for r in rows] == [["truck"], ["car"], ["person"], ["truck"]]  # each row's own
    assert all(r["object_id"] == "d0" and r["parse"] == "json" for r in rows)
    assert all(r["shown"][0] == {"id": "d0", "box": [200.0, 50.0, 90.0, 70.0]} for r in rows)


def test_rows_and_meta_record_how_each_answer_came_about(tmp_path):
    data = write_test_data(tmp_path, n_rows=3, images=False)
    out = tmp_path / "w.jsonl"
    llm = ScriptedChat("fake", lambda text, images: "The truck is box 2, so the answer is 2.")
    summary = run_method("llm-wrapper", data, out, backends={"llm": llm})
    rows = _lines(out)
    assert summary.parses == {"answer_line": 3}
    import hashlib

    assert rows[0]["prompt_sha256"] == hashlib.sha256(llm.seen[0][0].encode()).hexdigest()
    assert [c["id"] for c in rows[0]["shown"]] == ["c0", "c1", "c2", "c3"]
    meta = json.loads(out.with_suffix(".meta.json").read_text())
    environment = meta["environment"]
    assert environment["toolkit_version"] and environment["python"]
    commit = environment["toolkit_commit"]
    assert commit is None or len(commit.split("+")[0]) == 40
    # the scorer reads such a file as it is (the record keys are extra keys it ignores)
    from evaluators import score_predictions

    assert score_predictions(out, data).to_dict()["n"] == 3


def test_a_changed_config_is_refused_naming_each_key(tmp_path):
    data = write_test_data(tmp_path, n_rows=3, images=False)
    out = tmp_path / "w.jsonl"
    llm = ScriptedChat("fake", lambda text, images: '{"id": 2}')
    run_method("llm-wrapper", data, out, {"options": {"max_tokens": 48}, "limit": 2}, backends={"llm": llm})
    with pytest.raises(InputError) as caught:
        run_method("llm-wrapper", data, out, {"options": {"max_tokens": 96}, "fallback": "none"}, backends={"llm": llm})
    message = caught.value.message
    assert "was written with another config (" in message and "pass overwrite=True" in message
    assert "options.max_tokens: 48 -> 96" in message and "fallback: 'highest_score' -> 'none'" in message
    # the command names its own flag, not the Python argument
    with OpenAITestServer(lambda request: '{"id": 2}') as server:
        result = _run_cli(data, out, server.base_url, "--fallback", "none")
    assert isinstance(result.exception, InputError)  # printed as one line, exit 2, by the console script
    assert "pass --overwrite to start over" in result.exception.message
    assert "overwrite=True" not in result.exception.message


def _without_candidates(tmp_path: Path) -> Path:
    data = write_test_data(tmp_path, n_rows=3, images=True)
    table, provenance = read_table(data)
    index = table.schema.get_field_index("candidates")
    table = table.set_column(index, table.schema.field(index), pa.nulls(table.num_rows, table.schema.field(index).type))
    return write_table(table, data, provenance)


def test_a_method_that_needs_candidates_is_refused_before_any_work(tmp_path):
    data = _without_candidates(tmp_path)
    out = tmp_path / "cm.jsonl"
    command = [sys.executable, "-m", "llmrg_data.cli", "run", "category-match", "--data", str(data), "--out", str(out)]
    result = subprocess.run(command, capture_output=True, text=True, env={**os.environ, "COLUMNS": "400"})
    assert result.returncode == 2 and not result.stdout
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"error: {data}: no row has candidates")
    assert "`llmrg-data prepare talk2car --proposals FILE`" in lines[0] and "--candidates detector" in lines[0]
    assert not out.exists() and not out.with_suffix(".meta.json").exists()

    # methods that find their own boxes are not refused
    def answer(text, images):
        if "List the objects the command names" in text:
            return '{"objects": [{"type": "truck", "attributes": []}]}\n'
        return '{"id": 0}'

    llm = ScriptedChat("fake", answer)
    summary = run_method(
        "llm-rg",
        data,
        tmp_path / "rg.jsonl",
        {"options": {"candidates": "detector", "captions": "none"}},
        backends={"llm": llm, "detector": ScriptedDetector()},
    )
    assert summary.failed_rows == 0


class _VLM(ScriptedChat):
    pass


def test_cache_keys_hold_weights_token_limit_and_image_encoding(tmp_path):
    data = write_test_data(tmp_path, n_rows=2, images=True, frames=1)
    cache = tmp_path / "cache"

    def run(out: str, weights: str, **options) -> dict:
        vlm = ScriptedChat("same-folder-name", lambda t, i: "a red truck", identity={"name": "m", "weights": weights})
        llm = ScriptedChat("llm", lambda t, i: '{"id": 0}')
        config = {"options": options, "cache_dir": str(cache)}
        return run_method("llm-rg", data, tmp_path / out, config, backends={"llm": llm, "vlm": vlm}).cache["captions"]

    assert run("a.jsonl", "sha-a") == {"hits": 4, "misses": 4}  # 4 crops, each asked once, then in memory
    assert run("b.jsonl", "sha-a")["misses"] == 0  # the same checkpoint: all from the cache
    assert run("c.jsonl", "sha-b")["hits"] == 4  # another checkpoint, same folder name: nothing shared
    assert run("d.jsonl", "sha-b", caption_max_tokens=16)["misses"] == 4  # another token limit
    # the HTTP backend's identity holds the image encoding; HF models' their weights hash and dtype
    from methods.backends.openai import OpenAIChatBackend

    jpeg = OpenAIChatBackend("http://127.0.0.1:9/v1", "m", image_format="jpeg")
    png = OpenAIChatBackend("http://127.0.0.1:9/v1", "m", image_format="png")
    jpeg._server_info = png._server_info = None  # no server to ask
    jpeg._identified = png._identified = True  # nor a first reply to read the served model from
    assert role_identity(jpeg, max_tokens=8) != role_identity(png, max_tokens=8)
    assert role_identity(jpeg, max_tokens=8) != role_identity(jpeg, max_tokens=16)


def test_two_checkpoints_in_same_named_folders_hash_apart(tmp_path, monkeypatch):
    from methods.backends.weights import weights_sha256

    monkeypatch.setenv("LLMRG_DATA_MODEL_CACHE", str(tmp_path / "model-cache"))
    for parent, content in (("a", b"weights one"), ("b", b"weights two")):
        folder = tmp_path / parent / "Qwen2-VL-2B-Instruct"
        folder.mkdir(parents=True)
        (folder / "model.safetensors").write_bytes(content)
        (folder / "config.json").write_text("{}")
    first = weights_sha256(tmp_path / "a" / "Qwen2-VL-2B-Instruct")
    assert first != weights_sha256(tmp_path / "b" / "Qwen2-VL-2B-Instruct")
    assert weights_sha256(tmp_path / "a" / "Qwen2-VL-2B-Instruct") == first  # from the memo
    (tmp_path / "a" / "Qwen2-VL-2B-Instruct" / "model.safetensors").write_bytes(b"weights three")
    assert weights_sha256(tmp_path / "a" / "Qwen2-VL-2B-Instruct") != first  # changed file: hashed again


def _console_script() -> Path:
    script = Path(sys.executable).parent / "llmrg-data"
    if not script.is_file():
        pytest.skip(f"no llmrg-data console script beside {sys.executable}")
    return script


@pytest.mark.parametrize("how", ["pipe", "nohup", "sigint-ignored"])
def test_ctrl_c_saves_says_how_to_resume_and_exits_130(tmp_path, how):
    script = _console_script()
    data = write_test_data(tmp_path, n_rows=40, images=False)
    out = tmp_path / "w.jsonl"
    with OpenAITestServer(lambda request: '{"id": 2}', delay=0.05) as server:
        command = [str(script), "run", "llm-wrapper", "--data", str(data), "--out", str(out)]
        command += ["--llm-url", server.base_url, "--llm-model", "m", "--batch-size", "1", "--overwrite"]
        kwargs: dict = {"stdout": subprocess.PIPE, "stderr": subprocess.PIPE, "text": True}
        if how == "nohup":
            command = ["nohup", *command]
        if how == "sigint-ignored":  # what a non-interactive shell does for `nohup ... &`
            kwargs["preexec_fn"] = lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)
        process = subprocess.Popen(command, env={**os.environ, "COLUMNS": "200"}, **kwargs)
        try:
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and (not out.exists() or len(out.read_text().splitlines()) < 3):
                time.sleep(0.05)
            process.send_signal(signal.SIGINT)
            stdout, stderr = process.communicate(timeout=60)
        finally:
            if process.poll() is None:
                process.kill()
        assert process.returncode == 130, stderr
        saved = len(out.read_text().splitlines())
        lines = [line for line in stderr.splitlines() if line.strip() and "nohup" not in line]
        assert lines[-1].startswith(f"interrupted: {saved} rows saved in {out}; resume with: llmrg-data run ")
        assert 3 <= saved < 40 and "--overwrite" not in lines[-1]
        resume = shlex.split(lines[-1].split("resume with: ", 1)[1])
        finished = subprocess.run([str(script), *resume[1:]], capture_output=True, text=True, timeout=120)
    assert finished.returncode == 0, finished.stderr
    assert len(out.read_text().splitlines()) == 40
    meta = json.loads(out.with_suffix(".meta.json").read_text())
    assert meta["status"] == "complete" and meta["summary"]["resumed_rows"] == saved


def test_rows_record_their_captions_cache_keys(tmp_path):
    import sqlite3

    data = write_test_data(tmp_path, n_rows=2, images=True, frames=1)
    vlm = ScriptedChat("vlm", lambda t, i: "a red truck")
    llm = ScriptedChat("llm", lambda t, i: 'The truck.\n{"id": 2}')
    out = tmp_path / "rg.jsonl"
    run_method("llm-rg", data, out, {"cache_dir": str(tmp_path / "cache")}, backends={"llm": llm, "vlm": vlm})
    rows = _lines(out)
    stored = {key for (key,) in sqlite3.connect(tmp_path / "cache" / "cache.sqlite").execute("SELECT key FROM entries")}
    for row in rows:
        assert len(row["caption_keys"]) == len(row["shown"]) == 4
        assert set(row["caption_keys"]) <= stored
    assert rows[0]["caption_keys"] == rows[1]["caption_keys"]  # the same frame and boxes: the same captions


def test_rows_whose_extraction_failed_and_box_answers_record_parse_and_prompt(tmp_path):
    import hashlib

    data = write_test_data(tmp_path, n_rows=3, images=True)

    def answer(text, images):  # "park behind the truck": its answer; "follow that car": the prompt back
        if "List the objects the command names" in text:
            own = text.rsplit("Command:", 1)[1]
            if "truck" in own:
                return '{"objects": [{"type": "truck", "attributes": []}]}'
            return text if "car" in own else "I do not know."
        return '{"id": 0}'

    llm = ScriptedChat("llm", answer)
    out = tmp_path / "rg.jsonl"
    options = {"candidates": "detector", "captions": "none"}
    run_method("llm-rg", data, out, {"options": options}, backends={"llm": llm, "detector": ScriptedDetector()})
    extraction = [text for text, _ in llm.seen if "List the objects" in text]  # one per row, in row order
    rows = _lines(out)
    assert [(r.get("error"), r["parse"]) for r in rows] == [(None, "json"), ("echo", "none"), ("parse_failure", "none")]
    for row, prompt in list(zip(rows, extraction))[1:]:  # the failed rows: the extraction prompt's hash, the reply
        assert row["prompt_sha256"] == hashlib.sha256(prompt.encode()).hexdigest() and row["raw_output"]
        assert row["box"] is None and "categories" not in row
    # naive-vlm's box answers: how each box was read, and the prompt's hash
    replies = iter(['{"box_2d": [100, 250, 500, 750]}', "a box at [100, 250, 500, 750]", "no box"])
    vlm = ScriptedChat("vlm", lambda text, images: next(replies))
    naive = tmp_path / "naive.jsonl"
    run_method("naive-vlm", data, naive, {"options": {"box_format": "gemini"}, "batch_size": 3}, backends={"vlm": vlm})
    rows = _lines(naive)
    assert [r["parse"] for r in rows] == ["json", "box_text", "none"] and rows[2]["error"] == "parse_failure"
    assert [r["prompt_sha256"] for r in rows] == [hashlib.sha256(t.encode()).hexdigest() for t, _ in vlm.seen]


def test_a_row_the_detector_found_nothing_for_records_its_extraction(tmp_path):
    import hashlib

    class FindsNothing(ScriptedDetector):
        def detect(self, image, labels):
            self.calls.append(list(labels))
            return []

    data = write_test_data(tmp_path, n_rows=2, images=True)
    llm = ScriptedChat("llm", lambda text, images: 'One bus.\n{"objects": [{"type": "bus", "attributes": []}]}')
    out = tmp_path / "rg.jsonl"
    options = {"candidates": "detector", "captions": "none"}
    detector = FindsNothing()
    run_method("llm-rg", data, out, {"options": options}, backends={"llm": llm, "detector": detector})
    rows = _lines(out)
    assert [r["error"] for r in rows] == ["no_candidates"] * 2 and [r["categories"] for r in rows] == [["bus"]] * 2
    assert [r["parse"] for r in rows] == ["json"] * 2
    assert [r["prompt_sha256"] for r in rows] == [hashlib.sha256(t.encode()).hexdigest() for t, _ in llm.seen]


@pytest.mark.parametrize("method", ["crops-vlm", "boxes-captions-vlm"])
def test_a_baseline_row_the_detector_found_nothing_for_records_its_extraction(tmp_path, method):
    """The detection baselines record (A) as llm-rg does: the categories on every row, and on a row
    without detections how the extraction was read and its prompt's hash (no VLM was asked)."""
    import hashlib

    class FindsOnlyTrucks(ScriptedDetector):
        def detect(self, image, labels):
            self.calls.append(list(labels))
            return [] if any("bus" in label for label in labels) else super().detect(image, labels)

    data = write_test_data(tmp_path, n_rows=2, images=True)
    kinds = iter(["bus", "truck"])
    llm = ScriptedChat("llm", lambda text, images: f'{{"objects": [{{"type": "{next(kinds)}", "attributes": []}}]}}')
    vlm = ScriptedChat("vlm", lambda text, images: '{"id": 0}')
    out = tmp_path / "b.jsonl"
    options = (
        {"candidates": "detector", "captions": "none"} if method == "boxes-captions-vlm" else {"candidates": "detector"}
    )
    backends = {"llm": llm, "vlm": vlm, "detector": FindsOnlyTrucks()}
    run_method(method, data, out, {"options": options, "batch_size": 2}, backends=backends)
    rows = _lines(out)
    assert [r.get("error") for r in rows] == ["no_candidates", None]
    assert [r["categories"] for r in rows] == [["bus"], ["truck"]]
    assert (
        rows[0]["parse"] == "json" and rows[0]["prompt_sha256"] == hashlib.sha256(llm.seen[0][0].encode()).hexdigest()
    )
    assert len(vlm.seen) == 1  # only the row with a detection was asked


@pytest.mark.parametrize("method", ["llm-rg", "crops-vlm", "boxes-captions-vlm"])
def test_every_detection_method_records_each_extracted_category(tmp_path, method):
    """(A)'s record is one helper for all three methods: every type the extraction named, in order,
    even when two objects make the same detector phrase ("big car" from a big car and a "big car")."""
    data = write_test_data(tmp_path, n_rows=1, images=True)
    reply = '{"objects": [{"type": "car", "attributes": ["big"]}, {"type": "big car", "attributes": []}]}'
    llm = ScriptedChat("llm", lambda text, images: reply if "List the objects" in text else '{"id": 0}')
    vlm = ScriptedChat("vlm", lambda text, images: '{"id": 0}')
    options = {"candidates": "detector"} if method == "crops-vlm" else {"candidates": "detector", "captions": "none"}
    backends = {"llm": llm, "vlm": vlm, "detector": ScriptedDetector()}
    out = tmp_path / "m.jsonl"
    run_method(method, data, out, {"options": options}, backends=backends)
    assert [r["categories"] for r in _lines(out)] == [["car", "big car"]]
