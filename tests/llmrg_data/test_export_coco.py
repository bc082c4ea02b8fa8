"""``export coco``: prepared splits -> COCO/RefCOCO JSON, read back with pycocotools' COCO."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import pytest
from pycocotools.coco import COCO
from run_args import run_cli

from llmrg_data.export.coco import export_coco, table_to_coco, tokenize
from llmrg_data.loaders.robot import prepare_robot
from llmrg_data.loaders.robot_synthetic import generate_robot_capture
from llmrg_data.schema import provenance, read_table, rows_to_table, write_table


def load_coco(path: Path) -> COCO:
    with contextlib.redirect_stdout(io.StringIO()):
        return COCO(str(path))


@pytest.fixture(scope="module")
def robot_split(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = generate_robot_capture(tmp_path_factory.mktemp("capture") / "lab", n_images=5, seed=1)
    return prepare_robot(root, tmp_path_factory.mktemp("prepared")).paths["test"]


def test_robot_split_round_trips_through_pycocotools(tmp_path: Path, robot_split: Path, monkeypatch, capsys) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "test.json"
    code, output = run_cli(["export", "coco", str(robot_split), "--out", str(out)], monkeypatch, capsys)
    assert code == 0, output
    coco = load_coco(out)
    rows = read_table(robot_split)[0].to_pylist()
    frames = {r["frame_id"] for r in rows}
    assert len(coco.imgs) == len(frames)
    assert len(coco.anns) == len({(r["frame_id"], c["id"]) for r in rows for c in r["candidates"]})
    assert sorted(c["name"] for c in coco.cats.values()) == ["ball", "bottle", "box", "cup"]
    refs = coco.dataset["refs"]
    assert len(refs) == len(rows)
    for ref, row in zip(refs, rows):
        ann = coco.anns[ref["ann_id"]]
        image = coco.imgs[ref["image_id"]]
        assert ref["sample_id"] == row["sample_id"] and ref["split"] == "test"
        assert ann["bbox"] == row["target_box"] and ann["image_id"] == image["id"]
        assert ann["candidate_id"] == row["target_id"] and ann["source"] == "gt"
        assert coco.cats[ref["category_id"]]["name"] == row["target_category"]
        assert image["file_name"] == row["image_path"] and image["frame_id"] == row["frame_id"]
        assert (image["width"], image["height"]) == (row["image_width"], row["image_height"])
        assert ref["sentences"][0]["raw"] == row["expression"]
        assert ref["sent_ids"] == [ref["sentences"][0]["sent_id"]]
        # every candidate of the frame is an annotation of the image, with its box
        boxes = sorted(tuple(a["bbox"]) for a in coco.imgToAnns[image["id"]])
        assert boxes == sorted(tuple(c["box"]) for c in row["candidates"])
    assert "wrote" in output and f"{len(rows)} refs" in output
    info = json.loads(out.read_text())["info"]
    assert info["dataset"] == "robot" and info["bbox"].startswith("xywh")


def hidden_row(sample_id: str, frame: str, box: list[float] | None, category: str | None) -> dict:  # type: ignore[type-arg]
    return {
        "sample_id": sample_id,
        "dataset": "talk2car",
        "split": "test",
        "expression": "Park behind the silver car, please!",
        "frame_id": frame,
        "image_path": None,
        "image_width": 1600,
        "image_height": 900,
        "target_box": box,
        "target_category": category,
        "target_id": None,
    }


def test_rows_without_candidates_get_target_annotations_and_unlabelled_rows_are_skipped(tmp_path: Path) -> None:
    rows = [
        hidden_row("a", "f1", [10.0, 20.0, 30.0, 40.0], "vehicle.car"),
        hidden_row("b", "f1", [10.0, 20.0, 30.0, 40.0], "vehicle.car"),
        hidden_row("c", "f2", None, None),
    ]
    path = write_table(rows_to_table(rows), tmp_path / "test.parquet", provenance("talk2car", "test", []))
    out = tmp_path / "test.json"
    stats = export_coco(path, out)
    assert (stats.refs, stats.skipped_unlabelled, stats.target_annotations) == (2, 1, 1)
    coco = load_coco(out)
    assert [img["file_name"] for img in coco.imgs.values()] == ["f1", "f2"]
    refs = coco.dataset["refs"]
    assert refs[0]["ann_id"] == refs[1]["ann_id"] == 1  # one annotation per distinct target in a frame
    assert coco.anns[1]["source"] == "target" and coco.cats[coco.anns[1]["category_id"]]["name"] == "vehicle.car"
    assert refs[0]["sentences"][0]["tokens"] == ["park", "behind", "the", "silver", "car", "please"]
    kept = export_coco(path, out, keep_unlabelled=True)
    assert kept.refs == 3 and json.loads(out.read_text())["refs"][2]["ann_id"] is None


def test_nuscenes_style_targets_reuse_their_candidate(tmp_path: Path) -> None:
    candidate = {
        "id": "tok1",
        "category": "vehicle.car",
        "box": [1.0, 2.0, 3.0, 4.0],
        "source": "gt",
        "is_target": True,
    }
    other = {"id": "tok2", "category": None, "box": [5.0, 5.0, 5.0, 5.0], "source": "gt", "is_target": False}
    row = hidden_row("a", "f1", [1.0, 2.0, 3.0, 4.0], "vehicle.car") | {"candidates": [candidate, other]}
    payload, stats = table_to_coco(rows_to_table([row]))
    assert stats.annotations == 2 and stats.target_annotations == 0
    assert payload["refs"][0]["ann_id"] == 1
    assert {c["name"] for c in payload["categories"]} == {"vehicle.car", "object"}


def test_talk2car_val_exports(tmp_path: Path, prepared_talk2car: Path) -> None:
    out = tmp_path / "val.json"
    stats = export_coco(prepared_talk2car / "talk2car" / "val.parquet", out)
    assert stats.refs == 1163 and stats.skipped_unlabelled == 0
    coco = load_coco(out)
    assert len(coco.dataset["refs"]) == 1163
    assert all(coco.anns[r["ann_id"]]["bbox"] for r in coco.dataset["refs"])


def test_bad_input_is_one_line(tmp_path: Path, monkeypatch, capsys) -> None:  # type: ignore[no-untyped-def]
    code, err = run_cli(
        ["export", "coco", str(tmp_path / "nope.parquet"), "--out", str(tmp_path / "x.json")], monkeypatch, capsys
    )
    assert code == 2 and err.strip() == f"error: {tmp_path / 'nope.parquet'}: file not found"
    assert not (tmp_path / "x.json").exists()


def test_tokenize() -> None:
    assert tokenize("Turn left at the car's door, NOW.") == ["turn", "left", "at", "the", "car's", "door", "now"]


def test_out_that_is_the_data_file_is_refused(tmp_path: Path, robot_split: Path, monkeypatch, capsys) -> None:  # type: ignore[no-untyped-def]
    data = tmp_path / "test.parquet"
    data.write_bytes(robot_split.read_bytes())
    before = data.read_bytes()
    code, output = run_cli(
        ["export", "coco", str(data), "--out", str(tmp_path / "." / "test.parquet")], monkeypatch, capsys
    )
    assert code == 2 and output.strip() == (
        f"error: {tmp_path / 'test.parquet'}: is the data file: --out would overwrite it; choose another path"
    )
    assert data.read_bytes() == before
