"""``prepare robot``: the synthetic capture folder, depth -> 3D centres (and the target's distance),
the COCO categories as groups, the tabletop vocabulary when scoring, and every broken reference."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from run_args import run_cli

from llmrg_data.errors import InputError
from llmrg_data.loaders import robot
from llmrg_data.loaders.robot_synthetic import INTRINSIC, generate_robot_capture
from llmrg_data.schema import read_table


@pytest.fixture(scope="module")
def capture(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return generate_robot_capture(tmp_path_factory.mktemp("capture") / "lab", n_images=4, seed=3)


@pytest.fixture()
def broken(tmp_path: Path, capture: Path) -> Path:
    """A private copy of the capture to break."""
    return Path(shutil.copytree(capture, tmp_path / "lab"))


def load_json(path: Path) -> dict:  # type: ignore[type-arg]
    return json.loads(path.read_text())


def rewrite_expressions(root: Path, change) -> None:  # type: ignore[no-untyped-def]
    lines = [json.loads(line) for line in (root / "expressions.jsonl").read_text().splitlines()]
    change(lines)
    (root / "expressions.jsonl").write_text("".join(json.dumps(line) + "\n" for line in lines))


def rewrite_coco(root: Path, change) -> None:  # type: ignore[no-untyped-def]
    coco = load_json(root / "annotations.json")
    change(coco)
    (root / "annotations.json").write_text(json.dumps(coco))


def test_generator_writes_a_complete_capture(capture: Path) -> None:
    coco = load_json(capture / "annotations.json")
    assert len(coco["images"]) == 4
    for image in coco["images"]:
        assert Image.open(capture / "images" / image["file_name"]).size == (640, 480)
        depth = Image.open(capture / "depth" / Path(image["file_name"]).with_suffix(".png"))
        assert depth.mode.startswith("I") and depth.size == (640, 480)
    expressions = (capture / "expressions.jsonl").read_text().splitlines()
    assert len(expressions) >= 4
    again = generate_robot_capture(capture.parent / "again", n_images=4, seed=3)
    assert (again / "annotations.json").read_text() == (capture / "annotations.json").read_text()


def test_prepare_robot_rows(tmp_path: Path, capture: Path, monkeypatch, capsys) -> None:  # type: ignore[no-untyped-def]
    code, output = run_cli(
        ["prepare", "robot", "--root", str(capture), "--out", str(tmp_path / "out")], monkeypatch, capsys
    )
    assert code == 0, output
    table, meta = read_table(tmp_path / "out" / "robot" / "test.parquet")
    rows = table.to_pylist()
    coco = load_json(capture / "annotations.json")
    anns = {a["id"]: a for a in coco["annotations"]}
    expressions = [json.loads(line) for line in (capture / "expressions.jsonl").read_text().splitlines()]
    assert len(rows) == len(expressions)
    assert meta["dataset"] == "robot" and {s["name"] for s in meta["sources"]} >= {
        "annotations.json",
        "expressions.jsonl",
    }
    for row, expression in zip(rows, expressions):
        target = anns[expression["target_annotation_id"]]
        assert row["dataset"] == "robot" and row["split"] == "test"
        assert row["expression"] == expression["expression"]
        assert row["image_path"] == f"images/{expression['image']}" and row["frame_id"] == expression["image"]
        assert row["target_box"] == target["bbox"] and row["target_id"] == str(target["id"])
        assert row["expression_tags"] == expression["tags"]
        target_candidate = next(c for c in row["candidates"] if c["is_target"])
        assert row["target_box_3d"] == {  # the scorer's distance comes from depth
            "center": target_candidate["center_3d"],
            "size": None,
            "rotation": None,
            "frame": "camera",
        }
        assert row["target_category"] == next(c["name"] for c in coco["categories"] if c["id"] == target["category_id"])
        assert row["camera_intrinsic"] == INTRINSIC
        assert row["camera_extrinsic"]["rotation"] == [0.5, -0.5, 0.5, -0.5]
        assert row["ego_pose"] is not None and row["timestamp"] >= 1_700_000_000_000_000
        assert row["depth_path"] == f"depth/{Path(expression['image']).with_suffix('.png')}"
        image_anns = [a for a in coco["annotations"] if a["image_id"] == target["image_id"]]
        assert [c["id"] for c in row["candidates"]] == [str(a["id"]) for a in image_anns]
        assert [c["is_target"] for c in row["candidates"]] == [a["id"] == target["id"] for a in image_anns]
        for candidate, annotation in zip(row["candidates"], image_anns):
            # depth is whole millimetres and the box is rounded to 0.01 px: centres agree to a few mm
            np.testing.assert_allclose(candidate["center_3d"], annotation["center_3d"], atol=5e-3)
            assert candidate["distance"] == pytest.approx(np.linalg.norm(candidate["center_3d"]))
            assert candidate["source"] == "gt"


def test_depth_center_takes_the_median_of_valid_readings() -> None:
    depth = np.zeros((10, 10))
    depth[2:5, 2:6] = [[1.0, 1.0, 9.0, 0.0], [1.0, 2.0, 0.0, 0.0], [0.0, 0.0, 0.0, 3.0]]
    k = np.array([[10.0, 0, 5], [0, 10.0, 5], [0, 0, 1]])
    center = robot.depth_center(depth, [2.0, 2.0, 4.0, 3.0], k)  # pixels 2..5 x 2..4; valid: 1,1,9,1,2,3
    assert center[2] == pytest.approx(1.5)
    np.testing.assert_allclose(center[:2], [(4.0 - 5) * 1.5 / 10, (3.5 - 5) * 1.5 / 10])
    assert robot.depth_center(depth, [7.0, 7.0, 2.0, 2.0], k) is None
    assert robot.box_pixel_ranges([2.0, 2.0, 4.0, 3.0]) == (2, 5, 2, 6)
    assert robot.box_pixel_ranges([2.6, 0.2, 0.5, 0.2]) == (0, 0, 3, 3)  # contains no pixel centre


def test_capture_without_depth_or_cameras(broken: Path, tmp_path: Path) -> None:
    shutil.rmtree(broken / "depth")
    (broken / "cameras.json").unlink()
    (broken / "poses.jsonl").unlink()
    (broken / "capture.json").unlink()
    result = robot.prepare_robot(broken, tmp_path / "out")
    rows = read_table(result.paths["test"])[0].to_pylist()
    assert rows[0]["sample_id"] == "lab-000001"  # folder name + line number
    assert rows[0]["camera_intrinsic"] is None and rows[0]["depth_path"] is None and rows[0]["ego_pose"] is None
    assert all(c["center_3d"] is None for c in rows[0]["candidates"])
    assert all(row["target_box_3d"] is None for row in rows)  # no depth: the distance stays unknown


def test_coco_categories_are_the_groups_unless_mapped(broken: Path, tmp_path: Path) -> None:
    from llmrg_data.schema import read_metadata

    result = robot.prepare_robot(broken, tmp_path / "plain")
    meta = read_metadata(result.paths["test"])
    assert meta["category_groups"] == {"cup": "cup", "box": "box", "ball": "ball", "bottle": "bottle"}
    assert "taxonomy" not in meta["options"]  # the scorer picks the tabletop vocabulary for dataset robot

    mapped = robot.prepare_robot(broken, tmp_path / "mapped", category_groups={"cup": "container", "box": "container"})
    assert read_metadata(mapped.paths["test"])["category_groups"] == {
        "cup": "container",
        "box": "container",
        "ball": "ball",
        "bottle": "bottle",
    }
    capture = load_json(broken / "capture.json")
    (broken / "capture.json").write_text(
        json.dumps({**capture, "category_groups": {"bottle": "drink"}, "taxonomy": "driving-v2"})
    )
    from_file = read_metadata(robot.prepare_robot(broken, tmp_path / "file").paths["test"])
    assert from_file["category_groups"]["bottle"] == "drink" and from_file["options"]["taxonomy"] == "driving-v2"

    with pytest.raises(InputError, match="category_groups names 'mugg', not a category of annotations.json"):
        robot.prepare_robot(broken, tmp_path / "bad", category_groups={"mugg": "cup"})
    (broken / "capture.json").write_text(json.dumps({**capture, "category_groups": ["cup"]}))
    with pytest.raises(InputError, match="category_groups must be an object") as info:
        robot.prepare_robot(broken, tmp_path / "bad")
    assert info.value.path == str(broken / "capture.json") and not (tmp_path / "bad").exists()


def test_score_tags_robot_expressions_with_the_tabletop_vocabulary(  # type: ignore[no-untyped-def]
    tmp_path: Path, capture: Path, monkeypatch, capsys
) -> None:
    import methods

    split = robot.prepare_robot(capture, tmp_path / "out").paths["test"]
    methods.run_method("oracle", split, tmp_path / "oracle.jsonl")
    texts = [row["expression"] for row in read_table(split)[0].to_pylist()]
    assert any("closest to the robot" in t for t in texts) and any(t.endswith(" on the left") for t in texts)
    results = {}
    for name, extra in (("default", []), ("v1", ["--taxonomy", "driving-v1"])):
        out = tmp_path / f"{name}.json"
        args = ["score", str(tmp_path / "oracle.jsonl"), "--data", str(split), "--n-boot", "0", "--json", str(out)]
        code, output = run_cli([*args, *extra], monkeypatch, capsys)
        assert code == 0, output
        results[name] = load_json(out)
    default, v1 = results["default"], results["v1"]
    assert default["taxonomy_version"] == "tabletop-v1" and v1["taxonomy_version"] == "driving-v1"
    types = default["breakdowns"]["expression_type"]
    # "the ball closest to the robot": ordinal and spatial (the robot is the ego), never relational
    superlatives = sum("closest to the robot" in t or "furthest to the right" in t for t in texts)
    assert "relational" not in types and types["ordinal"]["n"] == superlatives
    assert types["spatial"]["n"] == superlatives + sum(t.endswith(" on the left") for t in texts)
    assert types["color"]["n"] == sum(t.split()[1] in ("red", "green", "blue", "yellow") for t in texts)
    assert v1["breakdowns"]["expression_type"]["category-only"]["n"] > types.get("category-only", {"n": 0})["n"]
    code, output = run_cli([*args, "--taxonomy", "driving-v9"], monkeypatch, capsys)
    lines = output.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "--taxonomy: unknown taxonomy 'driving-v9'" in lines[0]


def test_splits_and_ids_from_the_expressions(broken: Path, tmp_path: Path) -> None:
    def change(lines):  # type: ignore[no-untyped-def]
        for number, line in enumerate(lines):
            line["id"] = f"expr-{number}"
            line["split"] = "val" if number % 2 else "train"
        lines[0]["image"] = 1  # a COCO image id works too

    rewrite_expressions(broken, change)
    result = robot.prepare_robot(broken, tmp_path / "out")
    assert sorted(result.paths) == ["train", "val"]
    train = read_table(result.paths["train"])[0].to_pylist()
    assert train[0]["sample_id"] == "expr-0" and train[0]["frame_id"] == "frame_0000.jpg"


@pytest.mark.parametrize(
    ("breakage", "file", "message"),
    [
        (
            lambda r: rewrite_expressions(r, lambda ls: ls[1].update(image="nowhere.jpg")),
            "expressions.jsonl",
            "line 2: image 'nowhere.jpg' is not in annotations.json",
        ),
        (
            lambda r: rewrite_expressions(r, lambda ls: ls[0].update(target_annotation_id=999)),
            "expressions.jsonl",
            "line 1: target_annotation_id 999 is not in annotations.json",
        ),
        (
            lambda r: rewrite_expressions(r, lambda ls: ls[0].update(image="frame_0003.jpg")),
            "expressions.jsonl",
            "line 1: annotation 1 is on image frame_0000.jpg, not on 'frame_0003.jpg'",
        ),
        (
            lambda r: rewrite_expressions(r, lambda ls: ls[2].pop("expression")),
            "expressions.jsonl",
            "line 3: record has no expression text",
        ),
        (
            lambda r: (r / "expressions.jsonl").write_text('{"expression": "x"\n'),
            "expressions.jsonl",
            "line 1: not valid JSON",
        ),
        (
            lambda r: rewrite_coco(r, lambda c: c["annotations"][0].update(image_id=77)),
            "annotations.json",
            "annotations[0] (id 1): annotation is on image_id 77, not in images",
        ),
        (
            lambda r: rewrite_coco(r, lambda c: c["annotations"][1].update(bbox=[600.0, 10.0, 80.0, 20.0])),
            "annotations.json",
            "annotations[1] (id 2): bbox [600.0, 10.0, 80.0, 20.0] lies outside its 640x480 image",
        ),
        (
            lambda r: rewrite_coco(r, lambda c: c["annotations"][0].update(category_id=42)),
            "annotations.json",
            "category_id 42 is not in categories",
        ),
        (
            lambda r: rewrite_coco(r, lambda c: c["annotations"][1].update(id=1)),
            "annotations.json",
            "annotations[1] (id 1): duplicate annotation id 1",
        ),
        (
            lambda r: (r / "images" / "frame_0000.jpg").unlink(),
            "images/frame_0000.jpg",
            "image file not found (listed in annotations.json as id 1)",
        ),
        (
            lambda r: Image.new("I;16", (320, 240)).save(r / "depth" / "frame_0000.png"),
            "depth/frame_0000.png",
            "depth map is 320x240, its image is 640x480",
        ),
        (
            lambda r: Image.new("L", (640, 480)).save(r / "depth" / "frame_0000.png"),
            "depth/frame_0000.png",
            "depth image has mode L, expected 16-bit",
        ),
        (
            lambda r: (r / "cameras.json").write_text('{"head_rgbd": {"intrinsic": [[1, 0], [0, 1]]}}'),
            "cameras.json",
            "head_rgbd: intrinsic must be a 3x3 matrix",
        ),
        (
            lambda r: (r / "poses.jsonl").write_text(
                '{"image": "frame_0000.jpg", "translation": [0, 0], "rotation": [1, 0, 0, 0]}\n'
            ),
            "poses.jsonl",
            "line 1: pose.translation must be 3 finite numbers",
        ),
        (  # an integer beyond float64 (JSON allows it): one clear line, not an OverflowError
            lambda r: (r / "poses.jsonl").write_text(
                '{"image": "frame_0000.jpg", "translation": [0, 0, ' + "9" * 400 + '], "rotation": [1, 0, 0, 0]}\n'
            ),
            "poses.jsonl",
            "line 1: pose.translation must be 3 finite numbers",
        ),
        (
            lambda r: rewrite_coco(r, lambda c: c["annotations"][0].update(bbox=[0, 0, 10**400, 20])),
            "annotations.json",
            "annotations[0] (id 1): bbox has a coordinate beyond 100000 px",
        ),
        (lambda r: (r / "annotations.json").unlink(), "annotations.json", "file not found"),
    ],
    ids=[
        "expression-missing-image",
        "expression-missing-annotation",
        "annotation-on-other-image",
        "no-text",
        "bad-jsonl",
        "annotation-missing-image",
        "box-outside-image",
        "unknown-category",
        "duplicate-annotation",
        "image-file-missing",
        "depth-wrong-size",
        "depth-8-bit",
        "bad-intrinsic",
        "bad-pose",
        "pose-integer-beyond-float64",
        "bbox-integer-beyond-float64",
        "no-coco",
    ],
)
def test_broken_references_are_one_clear_error(  # type: ignore[no-untyped-def]
    broken: Path, tmp_path: Path, breakage, file: str, message: str, monkeypatch, capsys
) -> None:
    breakage(broken)
    out = tmp_path / "out"
    with pytest.raises(InputError) as info:
        robot.prepare_robot(broken, out)
    assert info.value.path == str(broken / file)
    assert message in info.value.line()
    code, err = run_cli(["prepare", "robot", "--root", str(broken), "--out", str(out)], monkeypatch, capsys)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0]
    assert not out.exists()


def test_label_studio_file_names_and_boxes_touching_the_border(broken: Path, tmp_path: Path) -> None:
    def change(coco):  # type: ignore[no-untyped-def]
        coco["images"][0]["file_name"] = "images/" + coco["images"][0]["file_name"]  # Label Studio style
        coco["annotations"][0]["bbox"] = [-0.004, 10.0, 640.008, 20.0]  # float round-off past both borders

    rewrite_coco(broken, change)
    rewrite_expressions(broken, lambda lines: lines[0].update(image="images/frame_0000.jpg"))
    rows = read_table(robot.prepare_robot(broken, tmp_path / "out").paths["test"])[0].to_pylist()
    assert rows[0]["image_path"] == "images/frame_0000.jpg" and rows[0]["depth_path"] == "depth/frame_0000.png"
    assert rows[0]["candidates"][0]["box"] == pytest.approx([0.0, 10.0, 640.0, 20.0])


def test_data_tags_and_category_groups_for_a_breakdown(tmp_path: Path, capture: Path) -> None:
    from evaluators.buckets import category_codes, data_tags_of
    from evaluators.ground_truth import load_ground_truth

    split = robot.prepare_robot(capture, tmp_path / "out", category_groups={"cup": "container"}).paths["test"]
    rows = read_table(split)[0].to_pylist()
    gt = load_ground_truth(split)
    codes, sets = data_tags_of(gt)
    assert [list(sets[c]) for c in codes] == [row["expression_tags"] for row in rows]  # the data's own tags
    assert set(sets) <= {("colour",), ("spatial",), ("depth",)}
    codes, labels = category_codes(gt)
    assert labels == ("ball", "bottle", "box", "container", "unknown")
    assert [labels[c] for c in codes] == [
        "container" if row["target_category"] == "cup" else row["target_category"] for row in rows
    ]

    without = tmp_path / "untagged"
    shutil.copytree(capture, without)
    rewrite_expressions(without, lambda lines: [line.pop("tags") for line in lines])
    untagged = load_ground_truth(robot.prepare_robot(without, tmp_path / "out2").paths["test"])
    assert data_tags_of(untagged) is None
    rewrite_expressions(without, lambda lines: lines[0].update(tags=["colour", "colour"]))
    partly = load_ground_truth(robot.prepare_robot(without, tmp_path / "out3").paths["test"])
    codes, sets = data_tags_of(partly)
    assert sets[codes[0]] == ("colour",) and all(sets[c] == ("(none)",) for c in codes[1:])
