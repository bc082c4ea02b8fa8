"""Evidence on every row kind: how the reply ended (finish_reason, truncated, content null), the
extraction step, the captions, ``parse`` everywhere, and a context-length error kept apart from a
structured-output refusal. llm-rg runs against a real HTTP server (methods.scripted.OpenAITestServer)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import httpx
import pytest

from methods import run_method
from methods.backends.base import ContextLengthError, Detection, Reply, reply_evidence
from methods.backends.openai import OpenAIChatBackend, exceeds_context, refuses_structured_output
from methods.scripted import OpenAITestServer, ScriptedChat, completion, request_text, write_test_data

# One command per row kind; the word after "the" picks what the scripted server answers.
KINDS = {
    "alpha": "ok",
    "bravo": "truncated",
    "charlie": "content_null",
    "delta": "parse_failure",
    "echo": "echo",
    "foxtrot": "backend_error",
    "golf": "context_length",  # the extraction's prompt is too long for the model
    "hotel": "no_candidates",  # the detector finds nothing
    "india": "extraction_truncated",
}
CONTEXT_MESSAGE = (
    "This model's maximum context length is 2048 tokens. However, you requested 2100 tokens "
    "(1588 in the messages, 512 in the completion). Please reduce the length of the messages or completion."
)


class _Detector:
    """Two detections of whatever it is asked for; nothing for 'hotel'."""

    name = "fake-dino"

    def detect(self, image: Any, labels: list[str]) -> list[Detection]:
        if any("hotel" in label for label in labels):
            return []
        return [
            Detection((200.0, 50.0, 90.0, 70.0), labels[0], 0.8),
            Detection((10.0, 60.0, 120.0, 90.0), labels[0], 0.6),
        ]


def _answer(request: dict[str, Any]) -> Any:
    text = request_text(request)
    word = text.rsplit('"', 2)[-2].split()[-1]  # the command's last word
    kind = KINDS[word]
    if "List the objects the command names" in text:
        if kind == "context_length":
            return 400, {"error": {"message": CONTEXT_MESSAGE, "code": "context_length_exceeded"}}
        if kind == "extraction_truncated":
            return 200, completion('Reasoning: one object.\n{"objects": [{"type": "ind', finish_reason="length")
        return "Reasoning: one object.\n" + json.dumps({"objects": [{"type": word, "attributes": ["red"]}]})
    if kind == "truncated":
        return 200, completion("Reasoning: object 0 is red and object 1 is", finish_reason="length")
    if kind == "content_null":
        return 200, completion(None)
    if kind == "parse_failure":
        return "I am not sure which one."
    if kind == "echo":
        return text + '\n{"id": 0}'
    if kind == "backend_error":
        return 422, {"error": {"message": "unprocessable request"}}
    return 'Reasoning: object 0 is red.\n{"reasoning": "object 0", "id": 0}'


def _lines(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines()]


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, dict[str, Any]], dict[str, Any], Any]:
    folder = tmp_path_factory.mktemp("evidence")
    words = list(KINDS)
    data = write_test_data(folder, n_rows=len(words), images=True, expressions=[f"go to the {w}" for w in words])
    out = folder / "rg.jsonl"
    captioner = ScriptedChat("captioner", lambda text, images: "a red box")
    config = {
        "llm": {"backend": "openai", "base_url": "", "model": "served", "max_retries": 0},
        "options": {"candidates": "detector", "captions": "vlm"},
    }
    with OpenAITestServer(_answer) as server:
        config["llm"]["base_url"] = server.base_url
        summary = run_method("llm-rg", data, out, config, backends={"detector": _Detector(), "vlm": captioner})
    rows = {KINDS[row_word]: row for row_word, row in zip(words, _lines(out))}
    return rows, json.loads(out.with_suffix(".meta.json").read_text()), summary


def test_every_row_says_how_it_was_read(run):
    rows, _, _ = run
    assert all(row.get("parse") for row in rows.values()), {k: r.get("parse") for k, r in rows.items()}
    assert rows["ok"]["parse"] == "json" and rows["backend_error"]["parse"] == "no_reply"
    assert rows["context_length"]["parse"] == "no_reply"


def test_an_answered_row_keeps_its_extraction_captions_and_finish_reason(run):
    rows, _, _ = run
    ok = rows["ok"]
    assert "error" not in ok and ok["object_id"] == "d0"
    assert ok["finish_reason"] == "stop" and "truncated" not in ok and "content_null" not in ok
    extraction = ok["extraction"]
    assert extraction["objects"] == [{"type": "alpha", "attributes": ["red"]}] and extraction["parse"] == "json"
    assert extraction["raw"].startswith("Reasoning: one object.") and extraction["finish_reason"] == "stop"
    assert len(extraction["prompt_sha256"]) == 64
    assert ok["captions"] == ["a red box", "a red box"] and len(ok["caption_keys"]) == 2
    assert [c["id"] for c in ok["shown"]] == ["d0", "d1"]


def test_a_reply_cut_by_the_token_limit_is_marked_truncated(run):
    rows, _, _ = run
    row = rows["truncated"]
    assert row["error"] == "parse_failure" and row["truncated"] is True and row["finish_reason"] == "length"
    cut = rows["extraction_truncated"]  # the extraction was cut: the row's last answer is the extraction's
    assert cut["error"] == "parse_failure" and cut["truncated"] is True
    assert cut["extraction"]["truncated"] is True and cut["extraction"]["error"] == "parse_failure"


def test_content_null_is_told_apart_from_an_empty_reply(run):
    rows, _, _ = run
    row = rows["content_null"]
    assert row["content_null"] is True and row["raw_output"] == "" and row["error"] == "parse_failure"
    assert all("content_null" not in r for kind, r in rows.items() if kind != "content_null")


def test_parse_failure_echo_and_backend_error_rows(run):
    rows, _, _ = run
    assert rows["parse_failure"]["error"] == "parse_failure" and rows["parse_failure"]["finish_reason"] == "stop"
    assert rows["echo"]["error"] == "echo"
    failed = rows["backend_error"]
    assert failed["error"] == "backend_error" and "HTTP 422" in failed["raw_output"]
    assert "finish_reason" not in failed and failed["extraction"]["parse"] == "json"


def test_no_candidates_row_keeps_the_extraction(run):
    rows, _, _ = run
    row = rows["no_candidates"]
    assert row["error"] == "no_candidates" and row["box"] is None
    assert row["parse"] == "json" and row["finish_reason"] == "stop"  # the extraction was its last answer
    assert row["extraction"]["objects"] == [{"type": "hotel", "attributes": ["red"]}]


def test_a_context_length_error_is_its_own_kind_and_keeps_the_schema(run):
    rows, meta, summary = run
    row = rows["context_length"]
    assert row["error"] == "context_length" and "maximum context length" in row["raw_output"]
    assert row["extraction"]["error"] == "context_length"
    assert summary.downgrades == {} and meta["backends"]["llm"]["downgrade"] is None
    sent = meta["sent"]["llm"]
    assert sent["structured_output"] == "json_schema" and "downgraded_at" not in sent
    assert sent["schema_requests"] == len(KINDS)  # every extraction was sent with its schema
    assert meta["structured_output"] == {"llm": "json_schema"}


def test_a_run_that_sends_no_schema_says_none(tmp_path):
    data = write_test_data(tmp_path, n_rows=2, images=False)
    out = tmp_path / "w.jsonl"
    config = {"llm": {"backend": "openai", "base_url": "", "model": "m"}}
    with OpenAITestServer(lambda request: '{"id": 2}') as server:
        config["llm"]["base_url"] = server.base_url
        run_method("llm-wrapper", data, out, config)
        assert not any("response_format" in r for r in server.requests)
    meta = json.loads(out.with_suffix(".meta.json").read_text())
    assert meta["structured_output"] == {"llm": "none"}
    assert meta["sent"]["llm"] == {"structured_output": "none", "schema_requests": 0, "plain_requests": 2}
    run_method("llm-wrapper", data, out, config)  # complete: a session that sends nothing keeps the record
    again = json.loads(out.with_suffix(".meta.json").read_text())
    assert again["sent"] == meta["sent"] and again["structured_output"] == {"llm": "none"}
    assert all(r["finish_reason"] == "stop" for r in _lines(out))


def _response(status: int, message: str, extra: dict[str, Any] | None = None) -> httpx.Response:
    return httpx.Response(status, json={"error": {"message": message, **(extra or {})}})


@pytest.mark.parametrize(
    "status, message",
    [
        (400, CONTEXT_MESSAGE),  # OpenAI, vLLM
        (400, "The decoder prompt (length 5000) is longer than the maximum model length of 4096."),  # vLLM
        (400, "the request exceeds the available context size, try increasing it"),  # llama.cpp
    ],
)
def test_context_length_wordings_are_not_refusals(status, message):
    response = _response(status, message)
    assert exceeds_context(response) and not refuses_structured_output(response)


def test_a_refusal_of_the_schema_is_still_a_refusal():
    response = _response(400, "response_format json_schema is not supported")
    assert refuses_structured_output(response) and not exceeds_context(response)
    assert not exceeds_context(_response(429, "rate limit: context length window"))


def test_the_backend_raises_context_length_and_keeps_sending_the_schema():
    def answer(request):
        if "long" in request_text(request):
            return 400, {"error": {"message": CONTEXT_MESSAGE}}
        return '{"id": 1}'

    schema = {"type": "object", "properties": {"id": {"type": "integer"}}}
    with OpenAITestServer(answer) as server:
        backend = OpenAIChatBackend(server.base_url, "m", max_retries=0)
        with pytest.raises(ContextLengthError, match="maximum context length"):
            backend.chat([{"role": "user", "content": "a long prompt"}], json_schema=schema)
        reply = backend.chat([{"role": "user", "content": "short"}], json_schema=schema)
        assert all("response_format" in r for r in server.requests)
        backend.close()
    assert backend.downgrade is None and backend.describe()["sent"]["structured_output"] == "json_schema"
    assert isinstance(reply, Reply) and reply == '{"id": 1}' and reply_evidence(reply) == {"finish_reason": "stop"}


def test_reply_evidence_and_pickling():
    import pickle

    reply = Reply("cut", finish_reason="length", content_null=False)
    assert reply.truncated and reply_evidence(reply) == {"finish_reason": "length", "truncated": True}
    again = pickle.loads(pickle.dumps(reply))
    assert again == "cut" and again.finish_reason == "length"
    assert reply_evidence("plain") == {} and reply_evidence(Reply("", content_null=True)) == {"content_null": True}


def test_vlm_rows_keep_their_evidence_and_captions(tmp_path):
    """naive-vlm: a cut box answer is truncated, a failed call has parse no_reply or context_length;
    boxes-captions-vlm: each shown candidate's caption is on the row."""
    from methods.backends.base import BackendError

    data = write_test_data(tmp_path, n_rows=3, images=True, expressions=["alpha", "bravo", "charlie"])

    def boxes(text, images):
        if "alpha" in text:
            return Reply("[10, 20, 3", finish_reason="length")
        if "bravo" in text:
            return ContextLengthError("HTTP 400: " + CONTEXT_MESSAGE)
        return BackendError("HTTP 422: unprocessable request")

    out = tmp_path / "naive.jsonl"
    run_method(
        "naive-vlm", data, out, {"options": {"box_format": "xyxy-pixels"}}, backends={"vlm": ScriptedChat("v", boxes)}
    )
    cut, long, failed = _lines(out)
    assert cut["error"] == "parse_failure" and cut["truncated"] is True and cut["finish_reason"] == "length"
    assert long["error"] == "context_length" and long["parse"] == "no_reply"
    assert failed["error"] == "backend_error" and failed["parse"] == "no_reply" and "finish_reason" not in failed

    out = tmp_path / "boxes.jsonl"
    chooser = ScriptedChat("v", lambda text, images: Reply('{"id": 2}', finish_reason="stop"))
    captioner = ScriptedChat("c", lambda text, images: "a grey shape")
    run_method("boxes-captions-vlm", data, out, {}, backends={"vlm": chooser, "captioner": captioner})
    rows = _lines(out)
    assert all(r["captions"] == ["a grey shape"] * 4 and len(r["caption_keys"]) == 4 for r in rows)
    assert all(r["object_id"] == "c2" and r["finish_reason"] == "stop" and r["parse"] == "json" for r in rows)
