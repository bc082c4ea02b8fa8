"""LLM-RG's stages and the baselines that share them, with scripted fakes: positions, LiDAR cues, captions,
extraction, the LLM-Wrapper prompt, batched detection and the stage pipeline."""

from __future__ import annotations

import json
import threading
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pytest
from synthetic_data import lidar_nuscenes

from llmrg_data.errors import InputError
from llmrg_data.schema import read_table, rows_to_table, write_table
from methods import run_method
from methods.positions import position_of
from methods.scripted import FixedLatencyDetector, conversation_parts, write_test_data
from methods.stage_pipeline import run_stages
from methods.stages.detect import detector_labels


class Chat:
    """A chat backend answering ``respond(text, images)``; records what it saw."""

    thread_safe = True

    def __init__(self, name: str, respond) -> None:
        self.name = name
        self.respond = respond
        self.seen: list[tuple[str, list]] = []
        self.schemas: list = []
        self._lock = threading.Lock()

    def chat(self, messages, *, max_tokens=512, json_schema=None):
        text, images = conversation_parts(messages)
        with self._lock:
            self.seen.append((text, images))
            self.schemas.append(json_schema)
        return self.respond(text, images)

    def chat_many(self, conversations, *, max_tokens=512, json_schema=None):
        return [self.chat(c, max_tokens=max_tokens, json_schema=json_schema) for c in conversations]


def _reasoner(text, images):
    if "List the objects the command names" in text:
        return 'Reasoning: a truck.\n{"objects": [{"type": "truck", "attributes": ["white"]}]}'
    return 'Object 0.\n{"reasoning": "r", "id": 0}'


def _lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def _select_prompts(chat: Chat) -> list[str]:
    return [text for text, _ in chat.seen if "Now the real command" in text]


def _objects(text: str) -> list[str]:
    return [line for line in text.split("Now the real command")[1].splitlines() if line.startswith("[")]


@pytest.fixture()
def data(tmp_path: Path) -> Path:
    return write_test_data(tmp_path, n_rows=6, images=True, frames=3)


# -- positions ------------------------------------------------------------------------------------
class OnlyLidar(Mapping):
    """A candidate whose annotated centre must never be read."""

    def __init__(self, values: dict) -> None:
        self.values = values

    def __getitem__(self, key):
        if key in ("center_3d", "distance"):
            raise AssertionError(f"read {key}")
        return self.values[key]

    def __iter__(self):
        return iter(self.values)

    def __len__(self):
        return len(self.values)


def test_lidar_position_reads_only_the_lidar_centroid():
    candidate = OnlyLidar({"lidar_centroid": [3.0, 0.0, 4.0], "center_3d": [9.0, 9.0, 9.0], "distance": 99.0})
    assert position_of(candidate, "lidar") == [3.0, 4.0, 5.0]
    assert position_of({"center_3d": [5.0, 1.0, 18.0], "distance": 18.7, "lidar_centroid": [1, 1, 1]}, "gt") == [
        5.0,
        18.0,
        18.7,
    ]
    assert position_of({"lidar_points": 0, "lidar_centroid": None, "center_3d": [1, 2, 3]}, "lidar") == [None] * 3


def _with_lidar(data: Path) -> Path:
    """The test split with a LiDAR centroid on every candidate that differs from its annotated centre."""
    table, meta = read_table(data)
    rows = table.to_pylist()
    for row in rows:
        for k, candidate in enumerate(row["candidates"]):
            candidate["lidar_centroid"] = [1.0 + k, 0.5, 7.0 + k]  # not center_3d
            candidate["lidar_points"] = 10
    return write_table(rows_to_table(rows), data.parent / "lidar.parquet", meta)


def test_lidar_source_on_data_candidates_never_shows_the_gt_centre(data, tmp_path):
    lidar = _with_lidar(data)
    llm = Chat("llm", _reasoner)
    options = {"position_source": "lidar", "captions": "none"}
    summary = run_method("llm-rg", lidar, tmp_path / "l.jsonl", {"options": options}, backends={"llm": llm})
    assert summary.errors == {}
    lines = _objects(_select_prompts(llm)[0])
    # c2's centre is [5, 1, 18] (18.7 m); its LiDAR cue [3, 0.5, 9] -> right 3.0, ahead 9.0, |.| 9.5.
    assert lines[2] == "[2, 'truck', '', [245, 85], [3.0, 9.0, 9.5]]"
    assert not any("18.0" in line or "18.7" in line for line in lines)
    meta = json.loads((tmp_path / "l.meta.json").read_text())
    assert meta["config"]["options"]["position_source"] == "lidar"
    # Data prepared without LiDAR cues is refused with one line, not shown as unknown positions.
    with pytest.raises(InputError, match="sample s000: position_source = 'lidar' but its candidates have no LiDAR cue"):
        run_method("llm-rg", data, tmp_path / "n.jsonl", {"options": options}, backends={"llm": llm})


def test_detections_get_their_own_lidar_cue_from_the_sweep(tmp_path):
    val, scene = lidar_nuscenes(tmp_path)
    row = read_table(val)[0].to_pylist()[0]
    assert row["lidar_path"].startswith("samples/LIDAR_TOP/") and np.asarray(row["lidar_to_camera"]).shape == (4, 4)
    car = next(c for c in row["candidates"] if c["id"] == scene.annotation_tokens["car_ahead"])
    # The detector finds the car's box: the cue comes from the sweep (the median of the points placed in the
    # car), equal to the loader's cue for that box, and not its annotated centre (2.0, 0.9, 15.0).
    llm = Chat(
        "llm",
        lambda t, i: (
            'Reasoning: car.\n{"objects": [{"type": "car", "attributes": []}]}'
            if "List the" in t
            else '{"reasoning": "r", "id": 0}'
        ),
    )
    detector = FixedLatencyDetector(0.0, boxes=[(car["box"], "car", 0.9)])
    options = {"candidates": "detector", "position_source": "lidar", "captions": "none"}
    run_method(
        "llm-rg",
        val,
        tmp_path / "d.jsonl",
        {"options": options},
        backends={"llm": llm, "detector": detector},
    )
    median = np.median(scene.placed_points["car_ahead"], axis=0)
    assert car["lidar_centroid"] == pytest.approx(median, abs=1e-4)
    right, ahead, distance = median[0], median[2], float(np.linalg.norm(median))
    line = _objects(_select_prompts(llm)[0])[0]
    assert line.endswith(f"[{right:.1f}, {ahead:.1f}, {distance:.1f}]]") and "15.0" not in line.split("]")[-3]
    # Without the sweep in the row (data prepared without --lidar) the run stops with one line.
    table, meta = read_table(val)
    bare = table.to_pylist()
    bare[0]["lidar_path"] = None
    path = write_table(rows_to_table(bare), tmp_path / "bare.parquet", meta)
    with pytest.raises(InputError, match="needs the row's lidar_path and lidar_to_camera: prepare .* --lidar"):
        run_method(
            "llm-rg",
            path,
            tmp_path / "b.jsonl",
            {"options": options, "images": str(scene.root)},
            backends={"llm": llm, "detector": detector},
        )


def test_gt_positions_need_data_candidates(data, tmp_path):
    llm = Chat("llm", _reasoner)
    detector = FixedLatencyDetector(0.0)
    options = {"candidates": "detector", "position_source": "gt", "captions": "none"}
    with pytest.raises(InputError, match="position_source = 'gt' needs candidates = 'data'"):
        run_method(
            "llm-rg", data, tmp_path / "g.jsonl", {"options": options}, backends={"llm": llm, "detector": detector}
        )


# -- extraction -----------------------------------------------------------------------------------
def test_detector_phrases_carry_the_attributes():
    # how the extraction answer is read: tests/methods/test_parse.py (parse_extraction)
    assert detector_labels([("car", ["white"]), ("tree", [])]) == ["white car", "tree"]
    assert detector_labels([("car", ["white"])], use_attributes=False) == ["car"]


def test_attributes_reach_the_detector_and_detection_is_batched(tmp_path):
    data = write_test_data(tmp_path, n_rows=10, images=True, frames=10)
    llm = Chat("llm", _reasoner)
    detector = FixedLatencyDetector(0.0)
    options = {"candidates": "detector", "captions": "none", "stage_batch": 4}
    out = tmp_path / "a.jsonl"
    summary = run_method("llm-rg", data, out, {"options": options}, backends={"llm": llm, "detector": detector})
    assert summary.errors == {} and summary.calls["detector"] == 10
    assert detector.batches == [4, 4, 2]  # one detector call per chunk of images
    assert {r["object_id"] for r in _lines(out)} == {"d0"}
    assert detector.asked == [["white truck"]] * 10  # the extracted attribute is in the detector's phrase
    extraction = [t for t, _ in llm.seen if "List the objects" in t][0]
    assert "attributes the command gives it" in extraction and extraction.rstrip().endswith("Reasoning:")


def test_the_stage_pipeline_gives_the_same_answers_as_one_chunk(tmp_path):
    data = write_test_data(tmp_path, n_rows=9, images=True, frames=9)
    outs = []
    for stage_batch in (2, 64):
        vlm = Chat("vlm", lambda t, images: f"a thing {images[0].width} px wide")
        llm = Chat(
            "llm",
            lambda t, i: (
                '{"reasoning": "r", "id": ' + str(len(t) % 4) + "}" if "Now the real" in t else _reasoner(t, i)
            ),
        )
        out = tmp_path / f"p{stage_batch}.jsonl"
        run_method(
            "llm-rg",
            data,
            out,
            {"options": {"candidates": "detector", "stage_batch": stage_batch}, "cache_dir": ""},
            backends={"llm": llm, "vlm": vlm, "detector": FixedLatencyDetector(0.0)},
        )
        outs.append(_lines(out))
    assert outs[0] == outs[1]


def test_run_stages_keeps_order_and_raises():
    seen = []

    def first(x):
        seen.append(("a", x))
        return x * 10

    def second(x):
        seen.append(("b", x))
        return x + 1

    assert run_stages([1, 2, 3], [first, second]) == [11, 21, 31]
    assert [x for s, x in seen if s == "a"] == [1, 2, 3] and [x for s, x in seen if s == "b"] == [10, 20, 30]

    def broken(x):
        if x == 20:
            raise ValueError("stage failed")
        return x

    with pytest.raises(ValueError, match="stage failed"):
        run_stages([1, 2, 3], [first, broken])


# -- captions -------------------------------------------------------------------------------------
def test_boxes_captions_vlm_has_a_separate_captioner(data, tmp_path):
    captioner = Chat("qwen2-vl", lambda t, images: "a blue truck")
    chooser = Chat("gemini", lambda t, images: 'The truck.\n{"reasoning": "r", "id": 2}')
    summary = run_method(
        "boxes-captions-vlm", data, tmp_path / "b.jsonl", backends={"vlm": chooser, "captioner": captioner}
    )
    assert all("Describe it in one short phrase" in t and len(i) == 1 for t, i in captioner.seen)
    assert len(captioner.seen) == 12 and len(chooser.seen) == 6
    assert all("numbered boxes" in t and "2: truck - a blue truck" in t for t, _ in chooser.seen)
    assert summary.models == {"vlm": "gemini", "captioner": "qwen2-vl"}
    assert {r["object_id"] for r in _lines(tmp_path / "b.jsonl")} == {"c2"}
    with pytest.raises(InputError, match="needs a captioner backend"):
        run_method("boxes-captions-vlm", data, tmp_path / "x.jsonl", backends={"vlm": chooser})


def test_llm_rg_captions_are_reused_by_boxes_captions_vlm(data, tmp_path):
    detector = FixedLatencyDetector(0.0)
    qwen = Chat("Qwen2-VL-7B-Instruct", lambda t, images: f"a thing {images[0].width} px wide")
    llm = Chat("mistral", _reasoner)
    options = {"candidates": "detector", "caption_max_tokens": 64}
    first = run_method(
        "llm-rg",
        data,
        tmp_path / "rg.jsonl",
        {"options": options},
        backends={"llm": llm, "vlm": qwen, "detector": detector},
    )
    assert first.cache["captions"]["misses"] == 12  # 3 frames x 4 detections
    again = Chat("Qwen2-VL-7B-Instruct", lambda t, images: "never asked")
    gemini = Chat("gemini", lambda t, images: '{"reasoning": "r", "id": 0}')
    second = run_method(
        "boxes-captions-vlm",
        data,
        tmp_path / "bc.jsonl",
        {"options": options},
        backends={"vlm": gemini, "captioner": again, "llm": llm, "detector": detector},
    )
    assert again.seen == [] and second.cache["captions"] == {"hits": 24, "misses": 0}
    assert "a thing 108 px wide" in gemini.seen[0][0]
    # Another caption token limit is another caption: asked again.
    third = run_method(
        "boxes-captions-vlm",
        data,
        tmp_path / "bc2.jsonl",
        {"options": {**options, "caption_max_tokens": 32}},
        backends={"vlm": gemini, "captioner": again, "llm": llm, "detector": detector},
    )
    assert third.cache["captions"]["misses"] == 12


# -- LLM-Wrapper ----------------------------------------------------------------------------------
def test_llm_wrapper_official_prompt(data, tmp_path):
    llm = Chat("mistral", lambda t, i: " 1.")
    detector = FixedLatencyDetector(
        0.0,
        boxes=[([10.0, 60.0, 120.0, 90.0], "car", 0.7), ([200.0, 50.0, 90.0, 70.0], "park behind the truck", 0.8123)],
    )
    out = tmp_path / "w.jsonl"
    summary = run_method(
        "llm-wrapper", data, out, {"options": {"candidates": "detector"}}, backends={"llm": llm, "detector": detector}
    )
    text = llm.seen[0][0]
    assert text == (
        "You are a helpful AI assistant, capable of understanding spatial information.\n"
        "In an image, there are 2 boxes:\n"
        "* In box 0: 'park behind the truck' with xyxy coordinates '[10.0, 60.0, 130.0, 150.0]' with score 0.7,\n"
        "* In box 1: 'park behind the truck' with xyxy coordinates '[200.0, 50.0, 290.0, 120.0]' with score 0.81.\n"
        "Which box is best matching 'park behind the truck' ? Answer with just the index of the best box. No explanation.\n"
        "Answer:\n"
    )
    assert llm.schemas[0] is None  # a bare index is asked for: no JSON schema
    rows = _lines(out)
    assert summary.errors == {} and rows[0]["object_id"] == "d1" and rows[0]["raw_output"] == " 1."
    assert rows[0]["box"] == [200.0, 50.0, 90.0, 70.0]
    meta = json.loads((tmp_path / "w.meta.json").read_text())
    assert set(meta["prompt_hashes"]) == {"llm_wrapper_official.v1"}
    # The detector gets the whole expression as its one phrase.
    assert summary.calls["detector"] == 3


def test_llm_wrapper_official_on_data_candidates_and_bad_answers(data, tmp_path):
    answers = iter(["2", "box two", "7", "0", "3", "1"])
    llm = Chat("mistral", lambda t, i: next(answers))
    out = tmp_path / "w.jsonl"
    run_method("llm-wrapper", data, out, {"fallback": "none", "batch_size": 6}, backends={"llm": llm})
    assert "* In box 2: 'truck' with xyxy coordinates '[200.0, 50.0, 290.0, 120.0]' with score 0.7," in llm.seen[0][0]
    rows = _lines(out)
    assert [r.get("object_id") for r in rows] == ["c2", None, None, "c0", "c3", "c1"]
    assert rows[1]["error"] == "parse_failure" and rows[2]["error"] == "id_out_of_range"


def test_stage_batch_is_a_speed_key_for_resume():
    from methods.config import comparable

    base = {"method": "llm-rg", "fallback": "none", "options": {"stage_batch": 4, "position_source": "lidar"}}
    other = {**base, "options": {"stage_batch": 32, "position_source": "lidar"}}
    assert comparable(base) == comparable(other)
    assert comparable(base) != comparable({**base, "options": {"stage_batch": 4, "position_source": "gt"}})
