"""Every built-in on the demo data (model methods through a scripted OpenAI-compatible server), scored by the CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from synthetic_data import demo_talk2car

from methods import run_method
from methods.scripted import OpenAITestServer, request_text


def _respond(request: dict) -> str:
    text = request_text(request)
    if "Describe it in one short phrase" in text:
        return "a grey car parked facing away"
    if "List the objects the command names" in text:
        return 'Reasoning: a car.\n{"objects": [{"type": "car", "attributes": []}]}'
    if "box_2d" in text:
        return '```json\n{"box_2d": [400, 300, 600, 500], "label": "car"}\n```'
    if "Answer with just the index" in text:
        return "0"
    return 'Reasoning: the first one.\n{"reasoning": "first", "id": 0}'


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    return demo_talk2car(tmp_path_factory.mktemp("demo"), n_frames=6, seed=3)


MODEL_CONFIGS = {
    "llm-rg": {"options": {"max_candidates": 4}},
    "naive-vlm": {"options": {"box_format": "gemini"}},
    "crops-vlm": {"options": {"max_candidates": 4}},
    "boxes-captions-vlm": {"options": {"max_candidates": 4}},
    "llm-wrapper": {},
}


@pytest.mark.slow
def test_all_nine_run_on_the_demo_and_score(demo, tmp_path):
    data, root = demo
    outs = {}
    with OpenAITestServer(_respond) as server:
        backend = {"backend": "openai", "base_url": server.base_url, "model": "scripted", "concurrency": 4}
        for method in ("oracle", "largest", "center", "category-match"):
            outs[method] = tmp_path / f"{method}.jsonl"
            run_method(method, data, outs[method])
        for method, config in MODEL_CONFIGS.items():
            outs[method] = tmp_path / f"{method}.jsonl"
            summary = run_method(
                method,
                data,
                outs[method],
                {**config, "images": str(root), "llm": backend, "vlm": backend, "captioner": backend},
            )
            assert summary.complete and summary.errors == {}, (method, summary.errors)
    assert any("image_url" in json.dumps(r) for r in server.requests)
    accuracy = {}
    for method, out in outs.items():
        report = tmp_path / f"{method}.score.json"
        result = subprocess.run(
            [
                sys.executable,
                "-m",
                "llmrg_data.cli.main",
                "score",
                str(out),
                "--data",
                str(data),
                "--json",
                str(report),
            ],
            capture_output=True,
            text=True,
        )
        assert result.returncode == 0, (method, result.stderr)
        scored = json.loads(report.read_text())
        assert scored["n"] == len(out.read_text().splitlines())
        assert scored["run"]["method"] == method
        accuracy[method] = scored["acc@0.5"]
    assert accuracy["oracle"] == max(accuracy.values())
    # naive-vlm's answer box_2d [400, 300, 600, 500] on 1600x900 -> [480, 360, 320, 180] px.
    first = json.loads(outs["naive-vlm"].read_text().splitlines()[0])
    assert first["box"] == pytest.approx([480.0, 360.0, 320.0, 180.0])
