"""The OpenAI-compatible HTTP backend against a real local server thread."""

from __future__ import annotations

import base64
import io
import json
from pathlib import Path

import pytest
from PIL import Image
from run_args import llm_wrapper_args
from typer.testing import CliRunner

from llmrg_data.errors import InputError
from methods import run_method
from methods.backends.base import BackendError, BackendFatalError
from methods.backends.openai import OpenAIChatBackend
from methods.parsing import ID_SCHEMA
from methods.scripted import OpenAITestServer, request_text, write_test_data


def _backend(server: OpenAITestServer, **kwargs) -> OpenAIChatBackend:
    kwargs.setdefault("backoff", 0.001)
    return OpenAIChatBackend(server.base_url, "test-model", **kwargs)


def test_request_body_text_and_images():
    with OpenAITestServer(lambda request: "hello") as server:
        backend = _backend(server)
        assert backend.chat([{"role": "user", "content": "plain"}], max_tokens=7) == "hello"
        image = Image.new("RGB", (40, 30), (255, 0, 0))
        parts = [{"type": "text", "text": "what is it?"}, {"type": "image", "image": image}]
        assert backend.chat([{"role": "user", "content": parts}]) == "hello"
        backend.close()
    first, second = server.requests
    assert first == {
        "model": "test-model",
        "messages": [{"role": "user", "content": "plain"}],
        "temperature": 0,
        "max_tokens": 7,
    }
    content = second["messages"][0]["content"]
    assert content[0] == {"type": "text", "text": "what is it?"}
    url = content[1]["image_url"]["url"]
    assert url.startswith("data:image/jpeg;base64,")
    decoded = Image.open(io.BytesIO(base64.b64decode(url.split(",", 1)[1])))
    assert decoded.format == "JPEG" and decoded.size == (40, 30)
    assert backend.stats["requests"] == 2 and backend.stats["prompt_tokens"] == 2


def test_text_only_parts_collapse_to_a_string():
    with OpenAITestServer(lambda request: "ok") as server:
        parts = [{"type": "text", "text": "a"}, {"type": "text", "text": "b"}]
        _backend(server).chat([{"role": "user", "content": parts}])
    assert server.requests[0]["messages"][0]["content"] == "a\nb"


def test_structured_output_and_plain_text_fallback():
    def strict_server(request):
        if "response_format" in request:
            return 400, {"error": {"message": "response_format is not supported by this server"}}
        return '{"reasoning": "r", "id": 1}'

    warnings: list[str] = []
    with OpenAITestServer(strict_server) as server:
        backend = _backend(server, on_warning=warnings.append)
        answers = [backend.chat([{"role": "user", "content": "q"}], json_schema=ID_SCHEMA) for _ in range(3)]
    assert answers == ['{"reasoning": "r", "id": 1}'] * 3
    assert server.requests[0]["response_format"]["type"] == "json_schema"
    assert server.requests[0]["response_format"]["json_schema"]["schema"] == ID_SCHEMA
    # Refused once: asked again without it, and never sent again.
    assert ["response_format" in r for r in server.requests] == [True, False, False, False]
    assert len(warnings) == 1 and "refused response_format (HTTP 400: response_format is not supported" in warnings[0]
    assert backend.describe()["structured_output"] == "off"
    assert backend.describe()["downgrade"]["status"] == 400

    with OpenAITestServer(lambda request: '{"id": 0}') as server:
        _backend(server, json_mode="off").chat([{"role": "user", "content": "q"}], json_schema=ID_SCHEMA)
        _backend(server, json_mode="json_object").chat([{"role": "user", "content": "q"}], json_schema=ID_SCHEMA)
    assert "response_format" not in server.requests[0]
    assert server.requests[1]["response_format"] == {"type": "json_object"}


def test_a_5xx_that_names_response_format_downgrades_at_once():
    """llama.cpp's server answers 500 for a schema it cannot turn into a grammar: no retries, plain text."""

    def llama_like(request):
        if "response_format" in request:
            return 500, {"error": {"code": 500, "message": "Unrecognized schema: json_schema", "type": "server_error"}}
        return '{"id": 1}'

    warnings: list[str] = []
    with OpenAITestServer(llama_like) as server:
        backend = _backend(server, on_warning=warnings.append)
        results = backend.chat_many_results(
            [[{"role": "user", "content": f"q{i}"}] for i in range(4)], json_schema=ID_SCHEMA
        )
        record = backend.describe()
    assert results == ['{"id": 1}'] * 4
    assert backend.stats["retries"] == 0 and len(warnings) == 1
    assert sum("response_format" in r for r in server.requests) <= backend.concurrency  # only those already sent
    assert record["structured_output"] == "off" and record["json_mode"] == "auto"
    assert record["downgrade"]["status"] == 500 and "json_schema" in record["downgrade"]["message"]
    assert record["tokens"] == {"prompt": 4, "completion": 4}  # the server's usage, summed


def test_a_5xx_that_does_not_name_it_is_retried_and_an_explicit_mode_stops_the_run():
    script = iter([(500, {"error": {"message": "CUDA out of memory"}}), '{"id": 0}'])
    with OpenAITestServer(lambda request: next(script)) as server:
        backend = _backend(server)
        assert backend.chat([{"role": "user", "content": "q"}], json_schema=ID_SCHEMA) == '{"id": 0}'
    assert backend.stats["retries"] == 1 and backend.downgrade is None
    assert all("response_format" in r for r in server.requests)

    with OpenAITestServer(lambda request: (400, {"error": {"message": "unknown field response_format"}})) as server:
        with pytest.raises(BackendFatalError, match="refused response_format .* json_mode = 'json_schema'"):
            _backend(server, json_mode="json_schema").chat([{"role": "user", "content": "q"}], json_schema=ID_SCHEMA)


def test_the_default_concurrency_suits_vllm():
    from methods.backends.factory import OPENAI_KEYS

    assert OPENAI_KEYS["concurrency"] == 32
    assert OpenAIChatBackend("http://127.0.0.1:1/v1", "m").concurrency == 32


def test_retries_on_429_and_5xx_then_succeeds():
    script = iter([(429, {"error": {"message": "slow down"}}, {"Retry-After": "0"}), (503, {"error": "busy"}), "done"])
    with OpenAITestServer(lambda request: next(script)) as server:
        backend = _backend(server)
        assert backend.chat([{"role": "user", "content": "q"}]) == "done"
    assert len(server.requests) == 3 and backend.stats["retries"] == 2


def test_retries_exhausted_is_a_row_error_not_a_crash():
    def flaky(request):
        return (500, {"error": {"message": "model crashed"}}) if "bad" in request_text(request) else "fine"

    with OpenAITestServer(flaky) as server:
        backend = _backend(server, max_retries=2, concurrency=3)
        results = backend.chat_many_results([[{"role": "user", "content": t}] for t in ("ok 1", "bad", "ok 2")])
        with pytest.raises(BackendError, match="HTTP 500 after 3 attempts: model crashed"):
            backend.chat_many([[{"role": "user", "content": "bad"}]])
    assert results[0] == "fine" and results[2] == "fine"
    assert isinstance(results[1], BackendError) and "after 3 attempts" in str(results[1])
    assert backend.stats["failures"] == 2


def test_timeouts_are_retried():
    with OpenAITestServer(lambda request: "late", delay=0.3) as server:
        backend = _backend(server, timeout=0.05, max_retries=1)
        with pytest.raises(BackendError, match="ReadTimeout after 2 attempts"):
            backend.chat([{"role": "user", "content": "q"}])
        backend.close()


def test_fatal_errors():
    with OpenAITestServer(lambda request: (401, {"error": {"message": "invalid api key"}})) as server:
        with pytest.raises(BackendFatalError, match="HTTP 401 \\(check the API key\\): invalid api key"):
            _backend(server).chat([{"role": "user", "content": "q"}])
    with OpenAITestServer(lambda request: (404, {"error": {"message": "model 'x' not found"}})) as server:
        with pytest.raises(BackendFatalError, match="HTTP 404 \\(wrong base URL or unknown model 'test-model'\\)"):
            _backend(server).chat([{"role": "user", "content": "q"}])
    port = server._httpd.server_address[1]  # closed now: nothing listens
    with pytest.raises(BackendFatalError, match=f"cannot connect to http://127.0.0.1:{port}/v1/chat/completions"):
        OpenAIChatBackend(f"http://127.0.0.1:{port}/v1", "m", backoff=0.001).chat([{"role": "user", "content": "q"}])


def test_api_key_from_the_named_variable(monkeypatch):
    monkeypatch.setenv("MY_TEST_KEY", "sk-secret")
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    with OpenAITestServer(lambda request: "ok") as server:
        _backend(server, api_key_env="MY_TEST_KEY").chat([{"role": "user", "content": "q"}])
        _backend(server).chat([{"role": "user", "content": "q"}])
    assert server.headers[0]["authorization"] == "Bearer sk-secret"
    assert "authorization" not in server.headers[1]
    monkeypatch.delenv("MY_TEST_KEY")
    with pytest.raises(BackendFatalError, match="environment variable MY_TEST_KEY \\(the API key\\) is not set"):
        OpenAIChatBackend("http://127.0.0.1:9/v1", "m", api_key_env="MY_TEST_KEY")


def test_concurrency_is_bounded_and_order_kept():
    def answer(request):
        return request_text(request).upper()

    with OpenAITestServer(answer, delay=0.05) as server:
        backend = _backend(server, concurrency=4)
        texts = [f"q{i}" for i in range(20)]
        replies = backend.chat_many([[{"role": "user", "content": t}] for t in texts])
        backend.close()
    assert replies == [t.upper() for t in texts]
    assert 2 <= server.max_active <= 4


def test_run_through_the_cli_against_the_server(tmp_path: Path, monkeypatch):
    data = write_test_data(tmp_path, n_rows=6, images=False)
    with OpenAITestServer(lambda request: 'Box 2 is the truck. {"reasoning": "truck", "id": 2}') as server:
        out = tmp_path / "runs" / "w.jsonl"
        result = CliRunner().invoke(
            __import__("llmrg_data.cli.main", fromlist=["app"]).app,
            [
                *llm_wrapper_args(data, out, server.base_url, "served-model"),
                "--concurrency",
                "3",
                "--quiet",
            ],
        )
    assert result.exit_code == 0, result.output
    assert "model llm: served-model" in result.output and "calls llm" in result.output  # the model on its own line
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert {r["object_id"] for r in rows} == {"c2"} and len(rows) == 6
    meta = json.loads((tmp_path / "runs" / "w.meta.json").read_text())
    assert meta["models"] == {"llm": "served-model"}
    assert meta["config"]["llm"]["base_url"] == server.base_url and meta["config"]["llm"]["concurrency"] == 3
    assert all(r["temperature"] == 0 and r["model"] == "served-model" for r in server.requests)


def test_a_fatal_backend_error_stops_the_run_and_it_resumes(tmp_path: Path):
    data = write_test_data(tmp_path, n_rows=6, images=False)
    state = {"calls": 0}

    def dies_after_two(request):
        state["calls"] += 1
        return '{"id": 0}' if state["calls"] <= 2 else (401, {"error": {"message": "key revoked"}})

    out = tmp_path / "w.jsonl"
    with OpenAITestServer(dies_after_two) as server:
        config = {"batch_size": 2, "llm": {"base_url": server.base_url, "model": "m", "concurrency": 1}}
        with pytest.raises(
            InputError, match="llm-wrapper: the backend stopped the run after 2 rows \\(run the same command"
        ):
            run_method("llm-wrapper", data, out, config)
        assert len(out.read_text().splitlines()) == 2
        state["calls"] = -100  # the key works again
        summary = run_method("llm-wrapper", data, out, config)
    assert summary.resumed_rows == 2 and summary.new_rows == 4 and summary.complete
    ids = [json.loads(line)["sample_id"] for line in out.read_text().splitlines()]
    assert ids == [f"s{i:03d}" for i in range(6)]


def test_proxy_settings_route_requests_through_the_full_client(monkeypatch):
    for name in ("http_proxy", "https_proxy", "all_proxy"):
        monkeypatch.delenv(name, raising=False)
        monkeypatch.delenv(name.upper(), raising=False)
    with OpenAITestServer(lambda request: "ok") as server:
        direct = _backend(server)
        assert direct._transport is not None and direct._client is None
        assert direct.chat([{"role": "user", "content": "hi"}]) == "ok"
        direct.close()
        monkeypatch.setenv("HTTPS_PROXY", "http://proxy.invalid:3128")
        monkeypatch.setenv("NO_PROXY", "127.0.0.1,localhost")
        proxied = _backend(server)
        assert proxied._client is not None and proxied._transport is None
        assert proxied.chat([{"role": "user", "content": "hi"}]) == "ok"  # NO_PROXY honoured by httpx
        proxied.close()
