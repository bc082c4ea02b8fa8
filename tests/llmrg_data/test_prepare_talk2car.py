"""`llmrg-data prepare talk2car` on the real commands, every released variant, and bad input."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from PIL import Image

from llmrg_data.loaders.talk2car import prepare_talk2car
from llmrg_data.schema import read_metadata, read_table

# --------------------------------------------------------------------------- real data


def test_real_val_and_test_match_the_files(prepared_talk2car: Path, shared_data: Path) -> None:
    for split, expected_rows in (("val", 1163), ("test", 2447)):
        table, meta = read_table(prepared_talk2car / "talk2car" / f"{split}.parquet")
        commands = json.loads((shared_data / "talk2car" / f"{split}_commands.json").read_text())["commands"]
        assert table.num_rows == expected_rows == len(commands)
        rows = table.to_pylist()
        for row, command in zip(rows, commands, strict=True):
            assert row["sample_id"] == command["command_token"]
            assert row["target_box"] == [float(v) for v in command["2d_box"]]
            assert row["frame_id"] == command["sample_token"]
            assert row["expression"] == command["command"]
            assert row["scene_id"] == command["scene_token"]
            assert row["target_id"] == command["box_token"]
            assert row["target_category"] == command["obj_name"]
            rotation = [float(v) for v in command["rotation"]]
            assert row["target_box_3d"]["rotation"] == (rotation if rotation[0] >= 0 else [-v for v in rotation])
            assert row["target_box_3d"]["frame"] == "camera"
            assert (row["image_width"], row["image_height"]) == (1600, 900)
            assert row["image_path"] == f"images/{command['t2c_img']}"
        assert meta["split"] == split
        assert meta["sources"][0]["name"] == f"{split}_commands.json"
        assert len(meta["sources"][0]["sha256"]) == 64


def test_real_data_round_trips_through_datasets(prepared_talk2car: Path, tmp_path: Path) -> None:
    datasets = pytest.importorskip("datasets", reason="datasets is in the [test]/[hf] extra")
    path = prepared_talk2car / "talk2car" / "val.parquet"
    loaded = datasets.load_dataset("parquet", data_files={"val": str(path)}, cache_dir=str(tmp_path))["val"]
    assert loaded.num_rows == 1163
    assert loaded.features["target_box"].feature.dtype == "float64"
    original = pq.read_table(path).to_pylist()
    assert loaded[0]["sample_id"] == original[0]["sample_id"]
    assert loaded[0]["target_box"] == original[0]["target_box"]
    assert loaded[10]["target_box_3d"] == original[10]["target_box_3d"]


def test_real_expr_attributes(talk2car_root: Path, shared_data: Path, tmp_path: Path) -> None:
    result = prepare_talk2car(talk2car_root, tmp_path, splits=["val"], expr_dir=shared_data / "talk2car-expr")
    assert result.summaries["val"].attributes == 1163
    row = read_table(result.paths["val"])[0].to_pylist()[0]
    assert row["target_attributes"]["description"] == "first gray car on left"
    assert row["target_attributes"]["color"] == "gray"
    names = [source["name"] for source in read_metadata(result.paths["val"])["sources"]]
    assert names == ["val_commands.json", "talk2car_expr_val.json"]


def test_real_rotations_follow_the_w_convention(prepared_talk2car: Path, shared_data: Path) -> None:
    """Every row of both real splits: ``target_box_3d.rotation`` has w >= 0 and is the file's rotation or its
    negation (one rotation); the files store w < 0 for 657 val and 1,362 test commands."""
    for split, flipped_in_file in (("val", 657), ("test", 1362)):
        rows = read_table(prepared_talk2car / "talk2car" / f"{split}.parquet")[0].to_pylist()
        commands = json.loads((shared_data / "talk2car" / f"{split}_commands.json").read_text())["commands"]
        negative_in_file = 0
        for row, command in zip(rows, commands, strict=True):
            stored = row["target_box_3d"]["rotation"]
            given = [float(v) for v in command["rotation"]]
            assert stored[0] >= 0, (split, row["sample_id"], stored)
            assert stored in (given, [-v for v in given]), (split, row["sample_id"])
            negative_in_file += given[0] < 0
        assert negative_in_file == flipped_in_file


def test_commands_files_directly_in_root(shared_data: Path, tmp_path: Path) -> None:
    """The layout the commands ship in (``*_commands.json`` directly in the folder, as ../shared/data has them)."""
    result = prepare_talk2car(shared_data / "talk2car", tmp_path / "out")
    assert list(result.paths) == ["val", "test"]
    assert read_table(result.paths["val"])[0].num_rows == 1163
    assert read_metadata(result.paths["test"])["sources"][0]["name"] == "test_commands.json"


def test_repository_layout_and_split_choice(talk2car_root: Path, tmp_path: Path) -> None:
    repo = tmp_path / "Talk2Car"
    shutil.copytree(talk2car_root / "commands", repo / "data" / "commands")
    result = prepare_talk2car(repo, tmp_path / "out", splits=["test"])
    assert list(result.paths) == ["test"]
    assert not (tmp_path / "out" / "talk2car" / "val.parquet").exists()


# --------------------------------------------------------------------------- variants (fixtures)


def _command(i: int, split: str = "val", **extra: object) -> dict[str, object]:
    record: dict[str, object] = {
        "command": f"follow the car number {i}",
        "command_token": f"{split}{i:030d}",
        "sample_token": f"frame{i // 2}",
        "scene_token": "scene0",
        "t2c_img": f"img_{split}_{i}.jpg",
    }
    record.update(extra)
    return record


def _full(i: int, split: str = "val") -> dict[str, object]:
    return _command(
        i,
        split,
        **{
            "2d_box": [100 + i, 200, 50, 40],
            "translation": [1.0, 0.5, 20.0],
            "size": [1.9, 4.5, 1.6],
            "rotation": ["1.0", "0.0", "0.0", "0.0"],
            "obj_name": "vehicle.car",
            "box_token": f"box{i}",
        },
    )


def _root(tmp_path: Path, files: dict[str, object]) -> Path:
    root = tmp_path / "root"
    (root / "commands").mkdir(parents=True, exist_ok=True)
    for split, payload in files.items():
        text = payload if isinstance(payload, str) else json.dumps(payload)
        (root / "commands" / f"{split}_commands.json").write_text(text)
    return root


def test_old_test_file_without_boxes_gives_null_targets(tmp_path: Path) -> None:
    old = [_command(i, "test") for i in range(6)]
    root = _root(tmp_path, {"test": {"commands": old, "scene_tokens": ["scene0"]}})
    result = prepare_talk2car(root, tmp_path / "out")
    summary = result.summaries["test"]
    assert (summary.rows, summary.null_targets) == (6, 6)
    assert summary.variant.startswith("no boxes")
    rows = read_table(result.paths["test"])[0].to_pylist()
    assert all(r["target_box"] is None and r["target_box_3d"] is None and r["target_category"] is None for r in rows)


def test_v10_val_without_2d_box_is_counted(tmp_path: Path) -> None:
    records = [_full(0), _full(1)]
    del records[1]["2d_box"]
    root = _root(tmp_path, {"val": {"commands": records, "scene_tokens": []}})
    result = prepare_talk2car(root, tmp_path / "out")
    assert result.summaries["val"].null_targets == 1
    rows = read_table(result.paths["val"])[0].to_pylist()
    assert rows[0]["target_box"] == [100.0, 200.0, 50.0, 40.0]
    assert rows[1]["target_box"] is None
    assert rows[1]["target_box_3d"]["center"] == [1.0, 0.5, 20.0]


def test_images_sizes_from_headers_and_missing_counted(tmp_path: Path) -> None:
    root = _root(tmp_path, {"val": {"commands": [_full(0), _full(1), _full(2)], "scene_tokens": []}})
    (root / "images").mkdir()
    Image.new("RGB", (800, 450)).save(root / "images" / "img_val_0.jpg")
    Image.new("RGB", (1600, 900)).save(root / "images" / "img_val_1.jpg")
    result = prepare_talk2car(root, tmp_path / "out")
    assert (result.summaries["val"].images_found, result.summaries["val"].missing_images) == (2, 1)
    rows = read_table(result.paths["val"])[0].to_pylist()
    assert [(r["image_width"], r["image_height"]) for r in rows] == [(800, 450), (1600, 900), (1600, 900)]


def test_proposals_become_candidates(tmp_path: Path) -> None:
    root = _root(tmp_path, {"val": {"commands": [_full(0), _full(1)], "scene_tokens": []}})
    centernet = [{"bbox": [10.5 + k, 20.25, 30.0, 40.0], "class": k % 3, "score": 1.0 - k / 64} for k in range(64)]
    proposals = {
        "val": {
            "0": {
                "img": "img_val_0.jpg",
                "command": "x",
                "command_token": "val" + "0" * 30,
                "tokenized_command": [],
                "referred_object": [1, 2, 3, 4],
                "centernet": centernet,
            }
        }
    }
    (tmp_path / "rpn.json").write_text(json.dumps(proposals))
    result = prepare_talk2car(root, tmp_path / "out", proposals=tmp_path / "rpn.json")
    summary = result.summaries["val"]
    assert (summary.candidates, summary.rows_with_candidates) == (64, 1)
    rows = read_table(result.paths["val"])[0].to_pylist()
    first = rows[0]["candidates"]
    assert len(first) == 64 and first[3]["box"] == [13.5, 20.25, 30.0, 40.0]
    assert first[3]["category"] == "0" and first[3]["source"] == "proposal" and first[0]["score"] == 1.0
    assert rows[1]["candidates"] is None


# --------------------------------------------------------------------------- bad input


def _bad(tmp_path: Path, payload: object) -> Path:
    return _root(tmp_path, {"val": payload})


BAD_INPUTS = [
    ("not json", "{", "not valid JSON (line 1 column 2)"),
    ("empty", "", "is empty"),
    ("wrong top-level", [1, 2], "expected an object with a 'commands' list, got list"),
    ("record not an object", {"commands": ["x"]}, "commands[0]: record is str"),
    (
        "no command_token",
        {"commands": [{k: v for k, v in _full(0).items() if k != "command_token"}]},
        "commands[0]: record has no command_token",
    ),
    (
        "duplicate token",
        {"commands": [_full(0), _full(0)]},
        "commands[1]: duplicate command_token val" + "0" * 30 + " (first at commands[0])",
    ),
    ("zero-size box", {"commands": [{**_full(0), "2d_box": [10, 10, 0, 5]}]}, "2d_box has non-positive size"),
    (
        "box outside image",
        {"commands": [{**_full(0), "2d_box": [1590, 10, 20, 5]}]},
        "2d_box [1590, 10, 20, 5] lies outside the 1600x900 image",
    ),
    ("3-number box", {"commands": [{**_full(0), "2d_box": [1, 2, 3]}]}, "2d_box must be 4 numbers"),
    (
        "integer beyond float64",
        {"commands": [{**_full(0), "2d_box": [1, 2, 10**400, 4]}]},
        "2d_box has a coordinate beyond 100000 px",
    ),
    (
        "string rotation",
        {"commands": [{**_full(0), "rotation": ["a", "0", "0", "0"]}]},
        "rotation has a non-numeric value 'a'",
    ),
    (
        "rotation integer beyond float64",
        {"commands": [{**_full(0), "rotation": [10**400, 0, 0, 0]}]},
        "rotation has a non-finite value 1000",
    ),
]


@pytest.mark.parametrize(("name", "payload", "message"), BAD_INPUTS, ids=[b[0] for b in BAD_INPUTS])
def test_bad_commands_file(cli, tmp_path: Path, name: str, payload: object, message: str) -> None:
    root = _bad(tmp_path, payload)
    # a good split beside it must not be written either
    (root / "commands" / "test_commands.json").write_text(json.dumps({"commands": [_full(0, "test")]}))
    result = cli("prepare", "talk2car", "--root", root, "--out", tmp_path / "out")
    assert result.code == 2, result
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    assert str(root / "commands" / "val_commands.json") in lines[0]
    assert message in lines[0]
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").rglob("*.parquet"))


def test_missing_folder_unknown_split_and_missing_split(cli, tmp_path: Path) -> None:
    result = cli("prepare", "talk2car", "--root", tmp_path / "nope", "--out", tmp_path / "out")
    assert result.code == 2 and f"{tmp_path / 'nope'}: folder not found" in result.stderr
    (tmp_path / "empty").mkdir()
    result = cli("prepare", "talk2car", "--root", tmp_path / "empty", "--out", tmp_path / "out")
    assert result.code == 2 and "has no train/val/test_commands.json in it, in commands/ or in data/commands/" in (
        result.stderr
    )
    assert "give the folder that holds them (Talk2Car's data/commands/) or a Talk2Car checkout" in result.stderr
    root = _root(tmp_path, {"val": {"commands": [_full(0)]}})
    result = cli("prepare", "talk2car", "--root", root, "--out", tmp_path / "out", "--split", "dev")
    assert result.code == 2 and "unknown split 'dev' (expected one of train, val, test)" in result.stderr
    result = cli("prepare", "talk2car", "--root", root, "--out", tmp_path / "out", "--split", "train")
    assert result.code == 2 and "train_commands.json: file not found" in result.stderr
    assert not (tmp_path / "out").exists()


def test_bad_optional_inputs(cli, tmp_path: Path) -> None:
    root = _root(tmp_path, {"val": {"commands": [_full(0)]}})
    (tmp_path / "rpn.json").write_text(
        json.dumps({"val": {"0": {"command_token": "t", "centernet": [{"bbox": [1, 2, -3, 4]}]}}})
    )
    result = cli("prepare", "talk2car", "--root", root, "--out", tmp_path / "out", "--proposals", tmp_path / "rpn.json")
    assert result.code == 2
    assert "rpn.json: val['0']: centernet[0] bbox has non-positive size" in result.stderr
    result = cli("prepare", "talk2car", "--root", root, "--out", tmp_path / "out", "--expr", tmp_path / "noexpr")
    assert result.code == 2 and "noexpr: folder not found" in result.stderr
    (tmp_path / "expr").mkdir()
    (tmp_path / "expr" / "talk2car_expr_train.json").write_text("{}")  # not a chosen split
    result = cli("prepare", "talk2car", "--root", root, "--out", tmp_path / "out", "--expr", tmp_path / "expr")
    assert result.code == 2 and "expr: has none of talk2car_expr_val.json" in result.stderr
    (tmp_path / "expr" / "talk2car_expr_val.json").write_text(json.dumps({"tok": "oops"}))
    result = cli("prepare", "talk2car", "--root", root, "--out", tmp_path / "out", "--expr", tmp_path / "expr")
    assert result.code == 2 and "talk2car_expr_val.json: tok: entry is str, expected an object" in result.stderr
    assert not (tmp_path / "out").exists()


def test_corrupt_image_is_named(cli, tmp_path: Path) -> None:
    root = _root(tmp_path, {"val": {"commands": [_full(0)]}})
    (root / "images").mkdir()
    (root / "images" / "img_val_0.jpg").write_bytes(b"not a jpeg")
    result = cli("prepare", "talk2car", "--root", root, "--out", tmp_path / "out")
    assert result.code == 2 and "img_val_0.jpg: not a readable image" in result.stderr


def test_cli_summary_table(cli, tmp_path: Path) -> None:
    root = _root(tmp_path, {"val": {"commands": [_full(0), _command(1)]}})
    result = cli("prepare", "talk2car", "--root", root, "--out", tmp_path / "out")
    assert result.code == 0, result
    assert "prepared talk2car" in result.stdout
    line = next(line for line in result.stdout.splitlines() if "│ val" in line)
    cells = [c.strip() for c in line.split("│") if c.strip()]
    assert cells[:5] == ["val", "partial boxes", "2", "1", "2"]
    assert (tmp_path / "out" / "talk2car" / "val.parquet").is_file()
