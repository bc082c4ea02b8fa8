"""Model identity: cache keys per checkpoint / served model, resume refuses another model, sessions in meta.json."""

from __future__ import annotations

import json
import sqlite3
import subprocess
from pathlib import Path
from typing import Any

import pytest
from run_args import CLI, llm_wrapper_args

from llmrg_data.errors import InputError
from methods import run_method
from methods.identity import identity_differences, role_identity
from methods.run_summary import RunInterrupted
from methods.runmeta import earlier_sessions
from methods.scripted import OpenAITestServer, ScriptedChat, completion, write_test_data


def _server_answering(served_model: str, fingerprint: str | None, reply: str = '{"id": 2}') -> OpenAITestServer:
    """A scripted OpenAI-compatible server whose completions name ``served_model`` and ``fingerprint``."""

    def answer(request: dict[str, Any]) -> Any:
        payload = completion(reply, served_model)
        if fingerprint is not None:
            payload["system_fingerprint"] = fingerprint
        return 200, payload

    return OpenAITestServer(answer)


def _entries(cache: Path) -> list[tuple[str, str, str]]:
    with sqlite3.connect(cache / "cache.sqlite") as db:
        return sorted(db.execute("SELECT kind, role, identity FROM entries"))


@pytest.mark.models
def test_two_detector_checkpoints_in_same_named_folders_get_their_own_entries(tmp_path):
    pytest.importorskip("torch")
    from methods.backends.hf_tiny import build_tiny_grounding_dino

    data = write_test_data(tmp_path, n_rows=6, images=True, frames=6)
    folders = [
        build_tiny_grounding_dino(tmp_path / part / "grounding-dino", seed=seed) for part, seed in (("a", 0), ("b", 1))
    ]
    cache = tmp_path / "cache"

    def run(out: str, folder: Path) -> Any:
        llm = ScriptedChat(
            "llm",
            lambda t, i: '{"objects": [{"type": "truck", "attributes": []}]}' if "List the" in t else '{"id": 0}',
        )
        config = {
            "options": {"candidates": "detector", "captions": "none"},
            "detector": {"backend": "hf", "path": str(folder), "box_threshold": 0.0, "text_threshold": 0.0},
            "cache_dir": str(cache),
        }
        return run_method("llm-rg", data, tmp_path / out, config, backends={"llm": llm})

    first = run("a.jsonl", folders[0])
    assert first.calls["detector"] == 6 and first.cache["detections"] == {"hits": 0, "misses": 6}
    second = run("b.jsonl", folders[1])  # another checkpoint in a folder of the same name: its own calls
    assert second.calls["detector"] == 6 and second.cache["detections"] == {"hits": 0, "misses": 6}
    again = run("a2.jsonl", folders[0])  # the first checkpoint again: every detection from the cache
    assert "detector" not in again.calls and again.cache["detections"] == {"hits": 6, "misses": 0}
    identities = {identity for _, _, identity in _entries(cache)}
    assert len(_entries(cache)) == 12 and len(identities) == 2
    sessions = [json.loads((tmp_path / f"{n}.meta.json").read_text())["sessions"] for n in ("a", "b")]
    hashes = [s[0]["identity"]["detector"]["weights_sha256"] for s in sessions]
    assert hashes[0] != hashes[1] and all(hashes)
    assert sessions[0][0]["identity"]["detector"]["name"] == sessions[1][0]["identity"]["detector"]["name"]


@pytest.mark.parametrize(("second", "differs"), [(("model-b", "fp-1"), "served_model"), (("model-a", "fp-2"), "fp")])
def test_captions_from_two_served_models_or_fingerprints_are_cached_apart(tmp_path, second, differs):
    data = write_test_data(tmp_path, n_rows=2, images=True, frames=1)
    cache = tmp_path / "cache"

    def run(out: str, served: str, fingerprint: str) -> Any:
        llm = ScriptedChat("llm", lambda t, i: '{"id": 0}')
        with _server_answering(served, fingerprint, "a red truck") as server:
            config = {
                "options": {"captions": "vlm"},
                "vlm": {"backend": "openai", "base_url": server.base_url, "model": "same-name"},
                "cache_dir": str(cache),
            }
            summary = run_method("llm-rg", data, tmp_path / out, config, backends={"llm": llm})
        return summary, server.requests

    first, _ = run("a.jsonl", "model-a", "fp-1")
    assert first.cache["captions"]["misses"] == 4
    repeat, _ = run("b.jsonl", "model-a", "fp-1")  # the same served model and fingerprint: from the cache
    assert repeat.cache["captions"]["misses"] == 0
    other, requests = run("c.jsonl", *second)
    assert other.cache["captions"]["misses"] == 4 and len(requests) == 1 + 4  # the first reply names the model
    assert len({identity for _, _, identity in _entries(cache)}) == 2


def _wrapper_config(base_url: str, **run: Any) -> dict[str, Any]:
    return {"llm": {"backend": "openai", "base_url": base_url, "model": "m"}, **run}


def test_resume_against_another_served_model_is_refused_and_the_file_left_unchanged(tmp_path):
    data = write_test_data(tmp_path, n_rows=60, images=False)
    out = tmp_path / "runs" / "w.jsonl"
    with _server_answering("a", "x") as server:
        run_method("llm-wrapper", data, out, _wrapper_config(server.base_url, limit=20))
    before = out.read_bytes(), out.with_suffix(".meta.json").read_bytes()
    assert len(before[0].splitlines()) == 20
    with _server_answering("b", "y") as other:
        with pytest.raises(InputError) as refused:
            run_method("llm-wrapper", data, out, _wrapper_config(other.base_url))
    assert refused.value.line() == (
        f"{out}: resume with a different model: llm.served_model 'a' -> 'b'; "
        "llm.system_fingerprint 'x' -> 'y' (pass overwrite=True to start over)"
    )
    assert (out.read_bytes(), out.with_suffix(".meta.json").read_bytes()) == before
    # Speed-only options may change: another base URL and concurrency serving the same model resume.
    with _server_answering("a", "x") as same:
        config = _wrapper_config(same.base_url)
        config["llm"]["concurrency"] = 4
        summary = run_method("llm-wrapper", data, out, config)
    assert summary.complete and summary.new_rows == 40
    meta = json.loads(out.with_suffix(".meta.json").read_text())
    assert [s["rows_written"] for s in meta["sessions"]] == [20, 40]


def test_cli_refuses_a_mixed_model_resume_with_one_line_and_exit_2(tmp_path):
    data = write_test_data(tmp_path, n_rows=8, images=False)
    out = tmp_path / "w.jsonl"
    with _server_answering("a", None) as server:
        first = subprocess.run(
            [*CLI, *llm_wrapper_args(data, out, server.base_url, "m"), "--limit", "4", "--quiet"],
            capture_output=True,
            text=True,
            timeout=120,
        )
    assert first.returncode == 0, first.stderr
    with _server_answering("b", None) as server:
        second = subprocess.run(
            [*CLI, *llm_wrapper_args(data, out, server.base_url, "m"), "--quiet"],
            capture_output=True,
            text=True,
            timeout=120,
        )
    assert second.returncode == 2
    assert second.stderr.strip().splitlines() == [
        f"error: {out}: resume with a different model: llm.served_model 'a' -> 'b' (pass --overwrite to start over)"
    ]
    assert len(out.read_text().splitlines()) == 4


def test_interrupted_and_resumed_run_keeps_both_sessions_with_their_tokens(tmp_path):
    data = write_test_data(tmp_path, n_rows=12, images=False)
    out = tmp_path / "w.jsonl"

    def stop_after_four(done: int, total: int) -> None:
        if done >= 4:
            raise KeyboardInterrupt

    with _server_answering("a", "x") as server:
        config = _wrapper_config(server.base_url, batch_size=2)
        with pytest.raises(RunInterrupted):
            run_method("llm-wrapper", data, out, config, on_progress=stop_after_four)
        asked_first = len(server.requests)
        run_method("llm-wrapper", data, out, config)
        asked_second = len(server.requests) - asked_first
    meta = json.loads(out.with_suffix(".meta.json").read_text())
    first, second = meta["sessions"]
    assert first["rows_written"] == 4 and second["rows_written"] == 8
    # the test server counts one prompt and one completion token per request
    assert first["tokens"] == {"prompt": asked_first, "completion": asked_first}
    assert second["tokens"] == {"prompt": asked_second, "completion": asked_second}
    assert first["ended"] and second["ended"] and first["started"] <= second["started"]
    assert [b["tokens"]["prompt"] for s in (first, second) for b in s["backends"]] == [asked_first, asked_second]
    assert first["identity"] == second["identity"]
    assert first["identity"]["llm"]["served_model"] == "a" and first["identity"]["llm"]["system_fingerprint"] == "x"


def test_older_metadata_becomes_one_merged_session_and_is_compared_on_shared_keys():
    previous = {
        "sessions": 2,
        "started": "2026-01-01T00:00:00+00:00",
        "date": "2026-01-02T00:00:00+00:00",
        "backends": {"llm": {"model": "m", "served_model": "a", "system_fingerprint": None, "tokens": {"prompt": 3}}},
    }
    (session,) = earlier_sessions(previous, 20)
    assert session["merged_sessions"] == 2 and session["rows_written"] == 20 and session["tokens"] is None
    assert session["ended"] == previous["date"] and session["backends"][0]["role"] == "llm"
    from methods.runmeta import resume_differences

    now = {"llm": {"name": "m", "served_model": "b", "system_fingerprint": None, "max_tokens": None}}
    assert resume_differences(previous, now, {}) == ["llm.served_model 'a' -> 'b'"]
    now["llm"]["served_model"] = "a"
    assert resume_differences(previous, now, {}) == []
    assert earlier_sessions({"sessions": 1}, 0) == []  # an older run that wrote nothing


def test_identity_record_and_differences():
    class Detector:
        name = "grounding-dino"
        box_threshold = 0.35

    assert role_identity(Detector(), max_tokens=None) == {
        "name": "grounding-dino",
        "box_threshold": 0.35,
        "max_tokens": None,
    }
    old = {"llm": {"served_model": "a", "system_fingerprint": "x"}, "vlm": {"name": "v"}}
    new = {"llm": {"served_model": "b", "system_fingerprint": "x"}}
    assert identity_differences(old, new) == ["llm.served_model 'a' -> 'b'", 'vlm {"name": "v"} -> <absent>']


def test_cache_ls_and_prune_by_role_identity_and_age(tmp_path):
    from typer.testing import CliRunner

    from llmrg_data.cli.main import app
    from methods.cache import DiskCache

    folder = tmp_path / "cache"
    cache = DiskCache(folder)
    dino_a = {"name": "grounding-dino", "weights_sha256": "a" * 64}
    dino_b = {"name": "grounding-dino", "weights_sha256": "b" * 64}
    vlm = {"name": "same-name", "served_model": "model-a", "system_fingerprint": "fp-1"}
    for i in range(3):
        cache.put("detections", f"a{i}", [{"box": [0, 0, 1, 1]}], role="detector", identity=dino_a)
    cache.put("detections", "b0", [], role="detector", identity=dino_b)
    cache.put("captions", "c0", "a red truck", role="vlm", identity=vlm)
    cache.close()
    with sqlite3.connect(folder / "cache.sqlite") as db:  # one entry last used 40 days ago
        db.execute("UPDATE entries SET last_used = last_used - 40 * 86400 WHERE key = 'a0'")
        db.execute("CREATE TABLE cache (kind TEXT, key TEXT, value TEXT)")  # an old-format cache
        db.execute("INSERT INTO cache VALUES ('detections', 'old', '[]')")
    runner = CliRunner()
    listed = runner.invoke(app, ["cache", "ls", "--cache-dir", str(folder), "--json"])
    assert listed.exit_code == 0, listed.output
    groups = sorted(json.loads(listed.output)["groups"], key=lambda g: (g["role"], -g["entries"]))
    assert [(g["role"], g["kind"], g["entries"]) for g in groups] == [
        ("detector", "detections", 3),
        ("detector", "detections", 1),
        ("vlm", "captions", 1),
    ]
    assert groups[0]["model"] == dino_a and groups[2]["model"]["served_model"] == "model-a"
    assert json.loads(listed.output)["old_format_entries"] == 1
    table = runner.invoke(app, ["cache", "ls", "--cache-dir", str(folder)])
    assert "grounding-dino, weights aaaaaaaaaaaa" in table.output and "served model-a, fingerprint fp-1" in table.output
    assert "1 entries in the old format" in table.output

    def prune(*args: str) -> str:
        result = runner.invoke(app, ["cache", "prune", "--cache-dir", str(folder), *args])
        assert result.exit_code == 0, result.output
        return result.output

    assert "removed 1 entries" in prune("--role", "detector", "--older-than", "30")
    assert "removed 1 entries" in prune("--identity", groups[1]["identity"])
    remaining = json.loads(runner.invoke(app, ["cache", "ls", "--cache-dir", str(folder), "--json"]).output)
    assert sorted((g["role"], g["entries"]) for g in remaining["groups"]) == [("detector", 2), ("vlm", 1)]
    assert "removed 4 entries" in prune("--all")  # 3 entries and the old-format one
    emptied = json.loads(runner.invoke(app, ["cache", "ls", "--cache-dir", str(folder), "--json"]).output)
    assert emptied["groups"] == [] and emptied["old_format_entries"] == 0
    # neither --all nor a filter: refused (no accidental wipe)
    with pytest.raises(InputError, match="give --all, or at least one of --role, --older-than, --identity"):
        runner.invoke(app, ["cache", "prune", "--cache-dir", str(folder)], catch_exceptions=False)


def test_a_changed_prompt_template_is_named_in_the_refusal():
    from methods.runmeta import resume_differences

    previous = {
        "sessions": [{"identity": {"llm": {"name": "m"}}, "rows_written": 3}],
        "prompt_hashes": {"a.v1": "1" * 64},
    }
    assert resume_differences(previous, {"llm": {"name": "m"}}, {"a.v1": "2" * 64}) == [
        "prompts.a.v1 '111111111111' -> '222222222222'"
    ]
    assert resume_differences(previous, {"llm": {"name": "m"}}, {"a.v2": "1" * 64}) == [
        "prompts.a.v1 '111111111111' -> <absent>",
        "prompts.a.v2 <absent> -> '111111111111'",
    ]


def test_ray_workers_with_different_models_stop_the_run():
    from methods.engine_ray import RayEngine
    from methods.identity import MixedModelsError

    engine = RayEngine.__new__(RayEngine)  # only the identity bookkeeping: no Ray needed
    engine._identity = {}
    engine._check_identity({"llm": {"served_model": "a"}})
    engine._check_identity({"llm": {"served_model": "a"}})
    with pytest.raises(
        MixedModelsError, match=r"two Ray workers answer with different models: llm.served_model 'a' -> 'b'"
    ):
        engine._check_identity({"llm": {"served_model": "b"}})
    assert engine.identity() == {"llm": {"served_model": "a"}}
