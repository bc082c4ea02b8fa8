"""The model methods with scripted fake backends: prompts, stages, caching, parsing accounting."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from methods import run_method
from methods.backends.base import BackendError, ChatBackend, DetectorBackend
from methods.scripted import ScriptedChat, ScriptedDetector, write_test_data


@pytest.fixture()
def data(tmp_path: Path) -> Path:
    return write_test_data(tmp_path, n_rows=6, images=True, frames=3)


def _lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_fakes_satisfy_the_protocols():
    assert isinstance(ScriptedChat("x", lambda t, i: ""), ChatBackend)
    assert isinstance(ScriptedDetector(), DetectorBackend)


def _object_lines(text: str) -> list[str]:
    body = text.split("Now the real command")[1]
    return [line for line in body.splitlines() if line.startswith("[")]


def test_llm_rg_with_data_candidates_captions_and_cache(data, tmp_path):
    vlm = ScriptedChat("fake-vlm", lambda text, images: f"a {images[0].width}px wide thing")

    def llm_answer(text, images):
        lines = _object_lines(text)
        truck = next(i for i, line in enumerate(lines) if "'truck'" in line)
        return f'The truck is object {truck}.\n{{"reasoning": "it is the truck", "id": {truck}}}'

    llm = ScriptedChat("fake-llm", llm_answer)
    out = tmp_path / "rg.jsonl"
    summary = run_method("llm-rg", data, out, backends={"llm": llm, "vlm": vlm})
    rows = _lines(out)
    assert [r["object_id"] for r in rows] == ["c2"] * 6
    assert rows[0]["reasoning"] == "it is the truck" and "object" in rows[0]["raw_output"]
    # (C) one caption per distinct (frame image, box): 3 frames x 4 candidates, cached within the run.
    assert len(vlm.seen) == 12
    assert summary.cache["captions"] == {"hits": 12, "misses": 12}
    assert summary.calls == {"llm": 6, "vlm": 12}
    # (D) the prompt lists [id, 'name', 'caption', [x, y]] with box centres and the worked examples.
    prompt = llm.seen[0][0]
    assert "[2, 'truck', 'a 108px wide thing', [245, 85]]" in _object_lines(prompt)
    assert "Example 1" in prompt and "Example 2" in prompt and "step by step" in prompt
    assert prompt.rstrip().endswith('Command: "park behind the truck"\nReasoning:')
    assert llm.schemas[0] is None  # the prompt asks for reasoning first: no JSON schema squeezes it
    # The caption crop carries the margin: the truck is 90 px wide, 10 % each side -> 108 px.
    assert vlm.seen and all(len(images) == 1 for _, images in vlm.seen)
    meta = json.loads((tmp_path / "rg.meta.json").read_text())
    assert set(meta["prompt_hashes"]) == {"llm_rg_select.v1", "llm_rg_caption.v2"}
    assert all(re.fullmatch(r"[0-9a-f]{64}", h) for h in meta["prompt_hashes"].values())
    assert meta["models"] == {"llm": "fake-llm", "vlm": "fake-vlm"}

    # A second run (another output, same cache folder) pays for no caption.
    vlm2 = ScriptedChat("fake-vlm", lambda text, images: "never asked")
    summary2 = run_method("llm-rg", data, tmp_path / "rg2.jsonl", backends={"llm": llm, "vlm": vlm2})
    assert vlm2.seen == [] and summary2.cache["captions"] == {"hits": 24, "misses": 0}
    assert _lines(tmp_path / "rg2.jsonl") == rows


def test_llm_rg_gt_positions_and_no_captions(data, tmp_path):
    llm = ScriptedChat("fake-llm", lambda text, images: "answer: 3")
    out = tmp_path / "rg3d.jsonl"
    options = {"position_source": "gt", "captions": "none"}
    summary = run_method("llm-rg", data, out, {"options": options}, backends={"llm": llm})
    assert summary.calls == {"llm": 6}
    lines = _object_lines(llm.seen[0][0])
    # [right, ahead, distance] from center_3d (x right, z ahead) and distance.
    assert lines[2] == "[2, 'truck', '', [245, 85], [5.0, 18.0, 18.7]]"
    assert "[right, ahead, distance]" in llm.seen[0][0] and "the annotated 3D centre" in llm.seen[0][0]
    assert {r["object_id"] for r in _lines(out)} == {"c3"}
    meta = json.loads((tmp_path / "rg3d.meta.json").read_text())
    assert set(meta["prompt_hashes"]) == {"llm_rg_select_3d.v2"}


def test_llm_rg_with_the_detector(data, tmp_path):
    def llm_answer(text, images):
        if "List the objects the command names" in text:
            command = text.split("Command:")[-1]
            return '{"objects": [{"type": "truck", "attributes": []}]}' if "truck" in command else "nothing useful"
        return '{"reasoning": "first", "id": 0}'

    llm = ScriptedChat("fake-llm", llm_answer)
    detector = ScriptedDetector()
    out = tmp_path / "det.jsonl"
    summary = run_method(
        "llm-rg",
        data,
        out,
        {"options": {"candidates": "detector", "captions": "none"}},
        backends={"llm": llm, "detector": detector},
    )
    rows = _lines(out)
    # Rows 0 and 3 say "truck": detections d0/d1, answer 0 -> d0 (the truck box).
    assert rows[0]["object_id"] == "d0" and rows[0]["box"] == [200.0, 50.0, 90.0, 70.0] and rows[0]["score"] == 0.8
    # The other commands' extraction gives no object: parse_failure, and no detection to fall back on
    # (a detector run never borrows the data's candidates).
    assert rows[1]["error"] == "parse_failure" and rows[1]["box"] is None and "fallback" not in rows[1]
    assert rows[1]["raw_output"] == "nothing useful"
    assert summary.errors == {"parse_failure": 4} and summary.fallbacks == {}
    # Rows 0 and 3 share a frame? No: frames are i % 3, so 0 and 3 share frame 0 -> one detector call, one hit.
    assert detector.calls == [["truck"]]
    assert summary.cache["detections"] == {"hits": 1, "misses": 1}
    assert summary.calls["detector"] == 1


def test_llm_wrapper_prompt_parse_failures_and_fallbacks(tmp_path):
    answers = {
        "command 0": '{"id": 2}',
        "command 1": "Answer: 9",  # ("Box 9" is no answer: this prompt asks for JSON, not a bare number)
        "command 2": "no idea",
        "command 3": '{"reasoning": "r", "id": 1}',
        "command 4": BackendError("HTTP 500"),
        "command 5": "id: 0",
    }
    data = write_test_data(tmp_path, n_rows=6, images=False, expressions=list(answers))
    llm = ScriptedChat("fake-llm", lambda text, images: answers[re.search(r'"(command \d)"', text).group(1)])
    out = tmp_path / "w.jsonl"
    config = {"fallback": "largest", "batch_size": 6, "options": {"prompt": "labels"}}
    summary = run_method("llm-wrapper", data, out, config, backends={"llm": llm})
    prompt = llm.seen[0][0]
    assert "Box 2: truck, [200, 50, 290, 120]" in prompt and "Box 0: car, [10, 60, 130, 150]" in prompt
    rows = _lines(out)
    assert [r.get("object_id") for r in rows] == ["c2", "c0", "c0", "c1", "c0", "c0"]
    assert [r.get("error") for r in rows] == [None, "id_out_of_range", "parse_failure", None, "backend_error", None]
    assert [r.get("fallback") for r in rows] == [None, "largest", "largest", None, "largest", None]
    assert rows[4]["raw_output"] == "HTTP 500"
    assert summary.errors == {"backend_error": 1, "id_out_of_range": 1, "parse_failure": 1}
    assert summary.fallbacks == {"largest": 3} and summary.call_failures == {"llm": 1}
    # The batch call failed at its 5th conversation, so each was asked again alone: 5 + 6 model calls.
    assert len(llm.seen) == 11 and summary.calls == {"llm": 6}


def test_llm_wrapper_max_candidates(data, tmp_path):
    llm = ScriptedChat("fake-llm", lambda text, images: '{"id": 1}')
    config = {"options": {"max_candidates": 2, "prompt": "labels"}}
    run_method("llm-wrapper", data, tmp_path / "w.jsonl", config, backends={"llm": llm})
    assert "Box 2" not in llm.seen[0][0]
    assert {r["object_id"] for r in _lines(tmp_path / "w.jsonl")} == {"c1"}  # the two best scores: c0, c1


@pytest.mark.parametrize(
    ("box_format", "answer", "expected"),
    [
        ("qwen2-vl", "<|box_start|>(625,278),(906,667)<|box_end|>", [200.0, 50.0, 90.0, 70.0]),
        ("gemini", '{"box_2d": [278, 625, 667, 906]}', [200.0, 50.0, 90.0, 70.0]),
        ("xyxy-pixels", '{"bbox": [200, 50, 290, 120]}', [200.0, 50.0, 90.0, 70.0]),
    ],
)
def test_naive_vlm_box_formats(box_format, answer, expected, data, tmp_path):
    vlm = ScriptedChat("fake-vlm", lambda text, images: answer)
    out = tmp_path / "n.jsonl"
    run_method("naive-vlm", data, out, {"options": {"box_format": box_format}}, backends={"vlm": vlm})
    box = _lines(out)[0]["box"]
    assert box == pytest.approx(expected, abs=0.2)
    assert vlm.seen[0][1][0].size == (320, 180)


def test_naive_vlm_downscales_and_maps_back(data, tmp_path):
    # Sent at 160x90; the model answers pixels of what it saw.
    vlm = ScriptedChat("fake-vlm", lambda text, images: '{"bbox": [100, 25, 145, 60]}')
    out = tmp_path / "n.jsonl"
    run_method(
        "naive-vlm", data, out, {"options": {"box_format": "xyxy-pixels", "max_side": 160}}, backends={"vlm": vlm}
    )
    assert vlm.seen[0][1][0].size == (160, 90)
    assert "pixels of this 160 x 90 image" in vlm.seen[0][0]
    assert _lines(out)[0]["box"] == [200.0, 50.0, 90.0, 70.0]


def test_naive_vlm_unreadable_box_falls_back(data, tmp_path):
    vlm = ScriptedChat("fake-vlm", lambda text, images: "I see a truck.")
    summary = run_method(
        "naive-vlm", data, tmp_path / "n.jsonl", {"options": {"box_format": "gemini"}}, backends={"vlm": vlm}
    )
    row = _lines(tmp_path / "n.jsonl")[0]
    assert row["error"] == "parse_failure" and row["fallback"] == "highest_score" and row["object_id"] == "c0"
    assert summary.errors == {"parse_failure": 6}


def test_crops_vlm_sends_one_crop_per_candidate(data, tmp_path):
    vlm = ScriptedChat("fake-vlm", lambda text, images: '{"reasoning": "r", "id": 2}')
    run_method("crops-vlm", data, tmp_path / "c.jsonl", {"options": {"crop_pad": 0.0}}, backends={"vlm": vlm})
    text, images = vlm.seen[0]
    assert [im.size for im in images] == [(120, 90), (20, 50), (90, 70), (24, 16)]
    assert "Object 0:" in text and "Object 3:" in text and 'A passenger says: "park behind the truck"' in text
    assert {r["object_id"] for r in _lines(tmp_path / "c.jsonl")} == {"c2"}


def test_boxes_captions_vlm_draws_numbered_boxes(data, tmp_path):
    def respond(text, images):
        if "Describe it" in text:
            return '"a blue truck"' if images[0].width > 100 else "something"
        return "The truck is box 2. Answer: 2"

    vlm = ScriptedChat("fake-vlm", respond)
    summary = run_method("boxes-captions-vlm", data, tmp_path / "b.jsonl", backends={"vlm": vlm, "captioner": vlm})
    final = [(t, ims) for t, ims in vlm.seen if "numbered boxes" in t]
    assert len(final) == 6
    text, images = final[0]
    assert "0: car - a blue truck" in text and "2: truck - a blue truck" in text and "1: pedestrian - something" in text
    drawn = images[0]
    assert drawn.size == (320, 180)
    # The outline of box 0 is drawn in the first colour at its left edge.
    assert drawn.getpixel((10, 100)) == (230, 25, 75)
    assert {r["object_id"] for r in _lines(tmp_path / "b.jsonl")} == {"c2"}
    assert summary.cache["captions"]["misses"] == 12


def test_image_root_resolution_and_missing_images(tmp_path):
    from llmrg_data.errors import InputError

    data = write_test_data(tmp_path / "d", n_rows=2, images=True, frames=2)
    vlm = ScriptedChat("fake-vlm", lambda text, images: '{"id": 0}')
    moved = tmp_path / "elsewhere"
    (tmp_path / "d" / "images").rename(moved)
    with pytest.raises(
        InputError, match="image 'images/frame_0.png' of sample s000 not found under .*: set images=ROOT"
    ):
        run_method("crops-vlm", data, tmp_path / "c.jsonl", backends={"vlm": vlm})
    moved_root = tmp_path / "root"
    moved_root.mkdir()
    moved.rename(moved_root / "images")
    summary = run_method("crops-vlm", data, tmp_path / "c.jsonl", {"images": str(moved_root)}, backends={"vlm": vlm})
    assert summary.rows == 2
    # A later row's missing image is found before any model call, with the count.
    (moved_root / "images" / "frame_1.png").unlink()
    with pytest.raises(
        InputError, match="sample s001: image 'images/frame_1.png' not found \\(1 of 2 rows miss their image\\)"
    ):
        run_method("crops-vlm", data, tmp_path / "c3.jsonl", {"images": str(moved_root)}, backends={"vlm": vlm})
    assert not (tmp_path / "c3.jsonl").exists()
    (moved_root / "images" / "frame_0.png").unlink()
    with pytest.raises(
        InputError, match="root/images/frame_0.png: image of sample s000 not found under images=.*root$"
    ):
        run_method("crops-vlm", data, tmp_path / "c2.jsonl", {"images": str(moved_root)}, backends={"vlm": vlm})
