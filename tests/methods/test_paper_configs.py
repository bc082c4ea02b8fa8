"""The paper's rows as shipped run configs: loadable by name, strict about unfilled models, runnable end to end.

Each config runs on the project's own demo data (the synthetic Talk2Car, and a synthetic
nuScenes prepared with --lidar for the LiDAR / GT-box rows) with its model tables swapped for
scripted in-process fakes.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from synthetic_data import demo_talk2car, lidar_nuscenes

from llmrg_data.errors import InputError
from methods import run_method
from methods.backends.base import Detection
from methods.config import load_config, resolve_config, shipped_configs
from methods.registry import load_method
from methods.scripted import conversation_parts

PAPER_ROWS = {
    "paper/llm-rg": "llm-rg",
    "paper/llm-rg-lidar": "llm-rg",
    "paper/llm-rg-gt-boxes": "llm-rg",
    "paper/naive-vlm": "naive-vlm",
    "paper/crops-vlm": "crops-vlm",
    "paper/boxes-captions-vlm": "boxes-captions-vlm",
    "paper/llm-wrapper": "llm-wrapper",
}


class Scripted:
    """A chat backend answering by prompt kind; records (text, images) and the schema of each call."""

    thread_safe = True

    def __init__(self, name: str) -> None:
        self.name = name
        self.seen: list[tuple[str, list]] = []
        self.schemas: list = []

    def reply(self, text: str, images: list) -> str:
        if "Describe it in one short phrase" in text:
            return "a grey metal car, boxy, parked facing away"
        if "List the objects the command names" in text:
            return 'Reasoning: a car.\n{"objects": [{"type": "car", "attributes": ["grey"]}]}'
        if "box_2d" in text:
            return '{"box_2d": [400, 300, 600, 500], "label": "car"}'
        if "Answer with just the index" in text:
            return "0"
        return 'Object 0 fits.\n{"reasoning": "first", "id": 0}'

    def chat(self, messages, *, max_tokens=512, json_schema=None):
        text, images = conversation_parts(messages)
        self.seen.append((text, images))
        self.schemas.append(json_schema)
        return self.reply(text, images)

    def chat_many(self, conversations, *, max_tokens=512, json_schema=None):
        return [self.chat(c, max_tokens=max_tokens, json_schema=json_schema) for c in conversations]


class BoxDetector:
    """Answers the given boxes (xywh) for every image, labelled with the first phrase asked."""

    name = "scripted-dino"
    thread_safe = True
    box_threshold = 0.35

    def __init__(self, boxes: list[list[float]]) -> None:
        self.boxes = boxes
        self.asked: list[list[str]] = []

    def detect(self, image, labels):
        self.asked.append(list(labels))
        return [Detection(tuple(box), labels[0], 0.9 - 0.1 * k) for k, box in enumerate(self.boxes)]


@pytest.fixture(scope="module")
def talk2car(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    return demo_talk2car(tmp_path_factory.mktemp("demo"), n_frames=4, seed=5)


@pytest.fixture(scope="module")
def nuscenes_lidar(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    """The synthetic nuScenes prepared with --lidar (GT candidates with LiDAR cues, rows with their sweep)."""
    return lidar_nuscenes(tmp_path_factory.mktemp("nusc"))


def _fakes(config: dict) -> tuple[dict, dict]:
    """The config without its model tables, and scripted backends for the roles they named."""
    backends = {}
    for role in ("llm", "vlm", "captioner", "detector"):
        if config.pop(role, None) is not None:
            backends[role] = BoxDetector([[500.0, 400.0, 200.0, 150.0]]) if role == "detector" else Scripted(role)
    return config, backends


def test_every_row_is_shipped_with_fallback_none_and_loads_by_name():
    assert set(PAPER_ROWS) <= set(shipped_configs())
    for name, method in PAPER_ROWS.items():
        config = load_config(name)
        assert config["method"] == method and config["fallback"] == "none", name
        assert load_config(f"{name}.toml") == config
    assert load_config("paper/llm-rg-lidar")["options"]["position_source"] == "lidar"
    assert load_config("paper/llm-rg-gt-boxes")["options"] == {
        "candidates": "data",
        "position_source": "lidar",
        "captions": "vlm",
        "caption_max_tokens": 64,
    }
    boxes = load_config("paper/boxes-captions-vlm")
    assert "Qwen2-VL" in boxes["captioner"]["path"] and boxes["vlm"]["model"] == "gemini-2.5-flash"
    with pytest.raises(InputError, match="nor a shipped config; shipped: .*paper/llm-rg"):
        load_config("paper/no-such-row")


@pytest.mark.parametrize("name", [n for n in PAPER_ROWS if n != "paper/naive-vlm"])
def test_an_unfilled_model_path_is_one_line(name):
    config = load_config(name)
    with pytest.raises(InputError, match=r"\[(llm|vlm)\] path is not filled in \(FILL IN: local folder of "):
        resolve_config(load_method(PAPER_ROWS[name]), config, name)


def test_the_cli_names_the_unfilled_key_and_exits_2(talk2car, tmp_path, monkeypatch, capsys):
    from llmrg_data.cli.main import main

    data, root = talk2car
    args = ["run", "llm-rg", "--config", "paper/llm-rg", "--data", str(data), "--out", str(tmp_path / "o.jsonl")]
    monkeypatch.setattr("sys.argv", ["llmrg-data", *args])
    with pytest.raises(SystemExit) as exited:
        main()
    assert exited.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert re.match(r"error: paper/llm-rg: \[llm\] path is not filled in \(FILL IN: .*Mistral-7B-Instruct", err)
    assert err.endswith("set it in a copy of the config, or set llm.path=... with --set")  # the flag, not config=
    assert not (tmp_path / "o.jsonl").exists()


@pytest.mark.parametrize(
    "name", ["paper/llm-rg", "paper/naive-vlm", "paper/crops-vlm", "paper/boxes-captions-vlm", "paper/llm-wrapper"]
)
def test_each_talk2car_row_runs_end_to_end_on_the_demo(name, talk2car, tmp_path):
    data, root = talk2car
    config, backends = _fakes(load_config(name))
    out = tmp_path / "run.jsonl"
    summary = run_method(PAPER_ROWS[name], data, out, {**config, "images": str(root)}, backends=backends)
    assert summary.complete and summary.errors == {} and summary.fallbacks == {}, summary.errors
    meta = json.loads(out.with_suffix(".meta.json").read_text())
    assert meta["config"]["fallback"] == "none" and meta["config"]["method"] == PAPER_ROWS[name]
    assert set(meta["models"]) == set(backends)
    if "detector" in backends:  # no baseline borrows the data's proposals: every answer is a detection
        assert {r["object_id"] for r in map(json.loads, out.read_text().splitlines())} == {"d0"}


@pytest.mark.parametrize("name", ["paper/llm-rg-lidar", "paper/llm-rg-gt-boxes"])
def test_the_lidar_rows_run_on_nuscenes_prepared_with_lidar(name, nuscenes_lidar, tmp_path):
    data, scene = nuscenes_lidar
    config, backends = _fakes(load_config(name))
    out = tmp_path / "run.jsonl"
    summary = run_method(PAPER_ROWS[name], data, out, config, backends=backends)
    assert summary.complete and summary.errors == {}
    meta = json.loads(out.with_suffix(".meta.json").read_text())
    assert meta["config"]["options"]["position_source"] == "lidar"
    select = [text for text, _ in backends["llm"].seen if "[right, ahead, distance]" in text]
    assert select and "the median of the LiDAR points inside its box" in select[0]


@pytest.mark.parametrize(
    ("reader", "parse", "error"),
    [("official_first_int", "official_first_int", None), ("strict", "none", "parse_failure")],
)
def test_the_llm_wrapper_row_reads_replies_as_its_authors_did(reader, parse, error, talk2car, tmp_path):
    data, root = talk2car
    config, backends = _fakes(load_config("paper/llm-wrapper"))
    assert config["options"]["reader"] == "official_first_int"  # the shipped row: the authors' first-integer reader
    backends["llm"].reply = lambda text, images: "In box 0: 'the car' is the best match."
    config["options"]["reader"] = reader  # the strict reader stays an option
    out = tmp_path / "run.jsonl"
    run_method("llm-wrapper", data, out, {**config, "images": str(root)}, backends=backends)
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert rows and {(r["parse"], r.get("error"), r.get("object_id")) for r in rows} == {
        (parse, error, "d0" if error is None else None)
    }
