"""``prepare nuscenes`` on a tiny nuScenes built here (the devkit comparisons: test_nuscenes_oracle.py).

2D-box rule per object of the test scene (see llmrg_data.geometry): ``car_ahead`` and
``pedestrian`` lie wholly in the image (bounds of the projected corners); ``border_car`` is cut
by the left border (hull of its corners intersected with the image: x starts at 0);
``crossing_truck`` crosses the image plane (hull of its in-front corners only, then clipped);
``behind_car`` and ``off_to_the_side`` have no 2D box and are no candidates.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from run_args import run_cli
from typer.testing import CliRunner

from llmrg_data import geometry
from llmrg_data.cli.main import app
from llmrg_data.errors import InputError
from llmrg_data.loaders import nuscenes as loader
from llmrg_data.loaders.nuscenes_synthetic import SyntheticNuScenes, write_synthetic_nuscenes
from llmrg_data.loaders.nuscenes_tables import NuScenesTables
from llmrg_data.schema import read_table

runner = CliRunner()


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> SyntheticNuScenes:
    return write_synthetic_nuscenes(tmp_path_factory.mktemp("nusc"))


@pytest.fixture(scope="module")
def nusc(scene: SyntheticNuScenes) -> NuScenesTables:
    tokens = [scene.camera_token, scene.previous_camera_token, *scene.non_key_camera_tokens]
    return NuScenesTables.read(scene.root, scene.version, tokens, lidar=True)


def write_commands(folder: Path, scene: SyntheticNuScenes, nusc, **overrides) -> Path:  # type: ignore[no-untyped-def]
    """Talk2Car-style commands on the scene: car_ahead (with a 2d_box) and the crossing truck (without)."""
    frame = loader.camera_frame(nusc, scene.camera_token)
    car = scene.annotation_tokens["car_ahead"]
    box = frame.boxes[frame.annotation_tokens.index(car)]
    commands = [
        {
            "command_token": "a" * 32,
            "command": "follow the car in front of us",
            "sample_token": scene.camera_token,
            "scene_token": scene.scene_token,
            "box_token": car,
            "obj_name": "vehicle.car",
            "2d_box": [int(round(v)) for v in box],
            **overrides,
        },
        {
            "command_token": "b" * 32,
            "command": "stop next to the truck on the right",
            "sample_token": scene.camera_token,
            "scene_token": scene.scene_token,
            "box_token": scene.annotation_tokens["crossing_truck"],
            "obj_name": "vehicle.truck",
        },
    ]
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "val_commands.json").write_text(json.dumps({"commands": commands, "scene_tokens": [scene.scene_token]}))
    return folder


def test_the_rule_for_each_kind_of_object(nusc, scene: SyntheticNuScenes) -> None:  # type: ignore[no-untyped-def]
    frame = loader.camera_frame(nusc, scene.camera_token)
    by_name = {n: frame.boxes[frame.annotation_tokens.index(t)] for n, t in scene.annotation_tokens.items()}
    assert by_name["border_car"][0] == 0.0  # cut by the left border
    truck = by_name["crossing_truck"]
    assert truck[0] + truck[2] == pytest.approx(1600) and truck[1] + truck[3] == pytest.approx(900)
    index = frame.annotation_tokens.index(scene.annotation_tokens["crossing_truck"])
    corners = geometry.box_corners(frame.centers[index], frame.sizes[index], frame.rotations[index])[0]
    assert (corners[:, 2] < 0).sum() == 4  # really crosses the image plane
    assert np.isnan(by_name["behind_car"]).all() and np.isnan(by_name["off_to_the_side"]).all()
    for name in ("car_ahead", "pedestrian"):
        x, y, w, h = by_name[name]
        assert x > 0 and y > 0 and x + w < 1600 and y + h < 900


def test_lidar_centroid_is_the_median_of_the_placed_points(nusc, scene: SyntheticNuScenes) -> None:  # type: ignore[no-untyped-def]
    frame = loader.camera_frame(nusc, scene.camera_token)
    names = ["car_ahead", "pedestrian", "border_car", "crossing_truck"]
    boxes = np.array([frame.boxes[frame.annotation_tokens.index(scene.annotation_tokens[n])] for n in names])
    centroids, counts = loader.lidar_cues_for_boxes(nusc, scene.camera_token, boxes)
    intrinsic = frame.intrinsic
    for name, centroid, count in zip(names, centroids, counts):
        placed = scene.placed_points[name]
        if name == "border_car":  # some of its points project left of the image (or into the 1 px margin)
            u = geometry.project_to_image(placed, intrinsic)[:, 0]
            placed = placed[u > 1]
            assert 0 < len(placed) < len(scene.placed_points[name])
        margin = scene.margin_points  # the ones that lie in this box and outside the 1 px margin count too
        margin_uv = geometry.project_to_image(margin, intrinsic)
        kept = geometry.in_image_mask(margin_uv, 1600, 900, margin=1.0)
        placed = np.concatenate(
            [placed, margin[kept & geometry.points_in_boxes_2d(margin_uv, boxes[names.index(name)])[0]]]
        )
        assert count == len(placed), name
        if count:
            # placed points were stored as float32 in the lidar frame: agreement to 0.1 mm
            np.testing.assert_allclose(centroid, np.median(placed, axis=0), atol=1e-4)
        else:
            assert np.isnan(centroid).all()


def test_prepare_nuscenes_writes_gt_candidates_and_lidar_cues(tmp_path: Path, nusc, scene: SyntheticNuScenes) -> None:  # type: ignore[no-untyped-def]
    commands = write_commands(tmp_path / "commands", scene, nusc)
    out = tmp_path / "out"
    result = runner.invoke(
        app,
        [
            "prepare",
            "nuscenes",
            "--root",
            str(scene.root),
            "--version",
            scene.version,
            "--commands",
            str(commands),
            "--out",
            str(out),
            "--lidar",
        ],
    )
    assert result.exit_code == 0, result.output
    table, meta = read_table(out / "talk2car-nuscenes" / "val.parquet")
    rows = table.to_pylist()
    assert [r["sample_id"] for r in rows] == ["a" * 32, "b" * 32]
    first, second = rows
    assert first["dataset"] == "talk2car-nuscenes" and first["frame_id"] == scene.camera_token
    assert first["image_path"].startswith("samples/CAM_FRONT/") and first["image_width"] == 1600
    assert first["camera_intrinsic"][0][0] == pytest.approx(1266.417)
    assert first["camera_extrinsic"]["rotation"] == pytest.approx([0.4998, -0.5030, 0.4997, -0.4974])
    assert first["ego_pose"]["translation"] == pytest.approx([411.4199, 1181.1975, 0.0])
    assert first["timestamp"] == nusc.get("sample_data", scene.camera_token)["timestamp"]
    categories = sorted(c["category"] for c in first["candidates"])
    assert categories == ["human.pedestrian.adult", "vehicle.car", "vehicle.car", "vehicle.truck"]
    target = [c for c in first["candidates"] if c["is_target"]]
    assert [c["id"] for c in target] == [scene.annotation_tokens["car_ahead"]]
    assert target[0]["center_3d"] == pytest.approx([2.0, 0.9, 15.0])
    assert target[0]["distance"] == pytest.approx(np.linalg.norm([2.0, 0.9, 15.0]))
    assert target[0]["visibility"] == "v80-100" and target[0]["lidar_points"] == 41
    assert target[0]["lidar_centroid"] == pytest.approx(np.median(scene.placed_points["car_ahead"], axis=0), abs=1e-4)
    truck = next(c for c in first["candidates"] if c["category"] == "vehicle.truck")
    # only the two margin-test points just inside 1 < u < W - 1, v < H - 1; the three within 1 px are dropped
    assert truck["lidar_points"] == 2 and truck["lidar_centroid"] is not None
    assert first["target_box_3d"]["frame"] == "camera"
    assert first["target_box_3d"]["center"] == pytest.approx([2.0, 0.9, 15.0])
    # a command without 2d_box gets the projection of its box_token
    assert second["target_box"] == pytest.approx(truck["box"])
    names = [s["name"] for s in meta["sources"]]
    assert "val_commands.json" in names and f"{scene.version}/sample_annotation.json" in names
    digests = {s["name"]: s["sha256"] for s in meta["sources"]}
    for table in ("sample_data", "sample_annotation", "ego_pose"):
        data = (scene.root / scene.version / f"{table}.json").read_bytes()
        assert digests[f"{scene.version}/{table}.json"] == hashlib.sha256(data).hexdigest()
    assert meta["options"]["lidar"] is True and "hull" in meta["options"]["box_rule"]
    assert "disagree" not in result.output


def test_disagreeing_2d_box_is_reported(tmp_path: Path, nusc, scene: SyntheticNuScenes) -> None:  # type: ignore[no-untyped-def]
    commands = write_commands(tmp_path / "commands", scene, nusc, **{"2d_box": [10, 10, 50, 50]})
    result = loader.prepare_nuscenes(scene.root, tmp_path / "out", commands, version=scene.version)
    summary = result.summaries["val"]
    assert summary.disagreements == 1 and summary.disagreement_examples[0].startswith("a" * 32)
    rows = read_table(result.paths["val"])[0].to_pylist()
    assert rows[0]["target_box"] == [10.0, 10.0, 50.0, 50.0]  # the command's ground truth is kept


def expect_error(args: list[str], message: str, out: Path, monkeypatch, capsys) -> None:  # type: ignore[no-untyped-def]
    code, err = run_cli(args, monkeypatch, capsys)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], err
    assert "Traceback" not in err
    assert not list(out.rglob("*.parquet")) and not list(out.rglob("*.tmp"))


def test_missing_table_is_one_clear_error(tmp_path: Path, nusc, scene, monkeypatch, capsys) -> None:  # type: ignore[no-untyped-def]
    root = tmp_path / "nusc"
    shutil.copytree(scene.root, root)
    (root / scene.version / "sample_annotation.json").unlink()
    commands = write_commands(tmp_path / "commands", scene, nusc)
    with pytest.raises(InputError, match="missing nuScenes tables: sample_annotation.json"):
        loader.prepare_nuscenes(root, tmp_path / "out", commands, version=scene.version)
    args = ["prepare", "nuscenes", "--root", str(root), "--version", scene.version, "--commands", str(commands)]
    expect_error(
        [*args, "--out", str(tmp_path / "out")], "sample_annotation.json", tmp_path / "out", monkeypatch, capsys
    )
    with pytest.raises(InputError, match="tables folder for version 'v1.0-trainval' not found"):
        loader.check_tables(root, "v1.0-trainval")


def broken_root(tmp_path: Path, scene: SyntheticNuScenes, table: str, content: str) -> Path:
    root = tmp_path / "nusc"
    shutil.copytree(scene.root, root)
    (root / scene.version / f"{table}.json").write_text(content)
    return root


@pytest.mark.parametrize(
    ("table", "content", "message"),
    [
        ("sample", "{not json", "sample.json: not a readable JSON table"),
        (
            "sample_data",
            '[{"token": "a", "timestamp": 1}, {"token": "b", "timest',
            "sample_data.json: not a readable JSON",
        ),
        ("ego_pose", '{"token": "x"}', "ego_pose.json: expected a list of records, got an object"),
        ("category", "[1, 2]", "category.json: record 0: expected a list of records, got an integer as a record"),
        ("instance", '[{"token": "a"}, {"category_token": "b"}]', "instance.json: record 1: record has no token"),
        ("sample", '[{"token": "a", "timestamp": "noon"}]', "sample.json: record 0: field 'timestamp' holds a string"),
        ("sensor", '[{"token": "a", "channel": ["CAM_FRONT"]}]', "sensor.json: record 0: field 'channel' holds a list"),
        (
            "calibrated_sensor",
            '[{"token": "a", "rotation": [1, "0"]}]',
            "record 0: field 'rotation' holds a list, expected a list of numbers",
        ),
    ],
)
def test_bad_tables_are_one_clear_error(
    tmp_path: Path, nusc, scene, table, content, message, monkeypatch, capsys
) -> None:  # type: ignore[no-untyped-def]
    root = broken_root(tmp_path, scene, table, content)
    commands = write_commands(tmp_path / "commands", scene, nusc)
    args = ["prepare", "nuscenes", "--root", str(root), "--version", scene.version, "--commands", str(commands)]
    expect_error([*args, "--out", str(tmp_path / "out")], message, tmp_path / "out", monkeypatch, capsys)


def test_dangling_reference_is_one_clear_error(tmp_path: Path, nusc, scene, monkeypatch, capsys) -> None:  # type: ignore[no-untyped-def]
    records = json.loads((scene.root / scene.version / "ego_pose.json").read_text())
    camera_pose = nusc.get("sample_data", scene.camera_token)["ego_pose_token"]
    kept = [r for r in records if r["token"] != camera_pose]
    root = broken_root(tmp_path, scene, "ego_pose", json.dumps(kept))
    commands = write_commands(tmp_path / "commands", scene, nusc)
    args = ["prepare", "nuscenes", "--root", str(root), "--version", scene.version, "--commands", str(commands)]
    message = f"sample_data.json: sample_data {scene.camera_token}: ego_pose_token {camera_pose} is in no record of ego_pose.json"
    expect_error([*args, "--out", str(tmp_path / "out")], message, tmp_path / "out", monkeypatch, capsys)


@pytest.mark.parametrize(
    ("table", "field", "value", "problem"),
    [
        ("sample_annotation", "translation", ["1", 2, 3], "translation is not 3 numbers"),
        ("sample_annotation", "rotation", [1, 0, 0], "rotation is not 4 numbers"),
        ("sample_annotation", "size", None, "size is not 3 numbers"),
        ("ego_pose", "translation", [1, 2], "translation is not 3 finite numbers"),
        ("ego_pose", "rotation", "north", "rotation is not 4 finite numbers"),
        ("ego_pose", "translation", [1, 2, 10**400], "translation is not 3 finite numbers"),  # beyond float64
        ("ego_pose", "rotation", [True, 0, 0, 0], "rotation is not 4 finite numbers"),
        ("sample_annotation", "translation", [1, 2, 10**400], "translation is not 3 numbers"),
    ],
)
def test_bad_vectors_of_the_records_kept_are_named(
    tmp_path: Path, nusc, scene, table, field, value, problem, monkeypatch, capsys
) -> None:  # type: ignore[no-untyped-def]
    """The poses and boxes are decoded only for the records kept: a bad one is still named, with its record."""
    sample_data = nusc.get("sample_data", scene.camera_token)
    if table == "ego_pose":
        token = sample_data["ego_pose_token"]
    else:
        token = scene.annotation_tokens["car_ahead"]
    records = json.loads((scene.root / scene.version / f"{table}.json").read_text())
    for record in records:
        if record["token"] == token:
            record[field] = value
    root = broken_root(tmp_path, scene, table, json.dumps(records))
    commands = write_commands(tmp_path / "commands", scene, nusc)
    args = ["prepare", "nuscenes", "--root", str(root), "--version", scene.version, "--commands", str(commands)]
    message = f"{table}.json: {table} {token}: {problem}"
    expect_error([*args, "--out", str(tmp_path / "out")], message, tmp_path / "out", monkeypatch, capsys)


def test_non_key_frames_get_interpolated_candidates(tmp_path: Path, nusc, scene: SyntheticNuScenes) -> None:
    commands = write_commands(tmp_path / "commands", scene, nusc, sample_token=scene.non_key_camera_tokens[1])
    result = loader.prepare_nuscenes(scene.root, tmp_path / "out", commands, version=scene.version)
    assert result.summaries["val"].non_key_frames == 1
    row = read_table(result.paths["val"])[0].to_pylist()[0]
    frame = loader.camera_frame(nusc, scene.non_key_camera_tokens[1])
    car = frame.annotation_tokens.index(scene.annotation_tokens["car_ahead"])
    candidate = next(c for c in row["candidates"] if c["id"] == scene.annotation_tokens["car_ahead"])
    assert candidate["center_3d"] == pytest.approx(frame.centers[car].tolist())
    assert row["target_box_3d"]["rotation"] == candidate["rotation_3d"] and candidate["rotation_3d"][0] >= 0


def test_command_rotation_takes_the_candidates_sign(tmp_path: Path, nusc, scene: SyntheticNuScenes) -> None:
    rotation = [-0.5, 0.5, -0.5, 0.5]
    commands = write_commands(
        tmp_path / "commands", scene, nusc, translation=[2.0, 0.9, 15.0], size=[1.9, 4.6, 1.6], rotation=rotation
    )
    result = loader.prepare_nuscenes(scene.root, tmp_path / "out", commands, version=scene.version)
    row = read_table(result.paths["val"])[0].to_pylist()[0]
    assert row["target_box_3d"]["rotation"] == [0.5, -0.5, 0.5, -0.5]


def test_command_frame_not_in_tables(tmp_path: Path, nusc, scene: SyntheticNuScenes) -> None:  # type: ignore[no-untyped-def]
    commands = write_commands(tmp_path / "commands", scene, nusc, sample_token="f" * 32)
    with pytest.raises(InputError) as info:
        loader.prepare_nuscenes(scene.root, tmp_path / "out", commands, version=scene.version)
    assert info.value.line() == (
        f"{commands / 'val_commands.json'}: commands[0] (command_token {'a' * 32}): "
        f"sample_token {'f' * 32} is not a sample_data token of {scene.version}"
    )
    commands = write_commands(tmp_path / "commands2", scene, nusc, sample_token=scene.lidar_token)
    with pytest.raises(InputError, match="is a LIDAR_TOP record, expected a camera image"):
        loader.prepare_nuscenes(scene.root, tmp_path / "out", commands, version=scene.version)
    commands = write_commands(tmp_path / "commands3", scene, nusc, box_token="e" * 32)
    with pytest.raises(InputError, match=f"box_token {'e' * 32} is not an annotation of sample"):
        loader.prepare_nuscenes(scene.root, tmp_path / "out", commands, version=scene.version)
    other = scene.previous_annotation_tokens["car_ahead"]  # the same car, annotated in the sample before
    commands = write_commands(tmp_path / "commands4", scene, nusc, box_token=other)
    with pytest.raises(InputError, match=f"box_token {other} is not an annotation of sample {scene.sample_token}"):
        loader.prepare_nuscenes(scene.root, tmp_path / "out", commands, version=scene.version)
    assert not (tmp_path / "out").exists()


def test_unreadable_point_cloud(tmp_path: Path, nusc, scene, monkeypatch, capsys) -> None:  # type: ignore[no-untyped-def]
    root = tmp_path / "nusc"
    shutil.copytree(scene.root, root)
    lidar = root / scene.lidar_file.relative_to(scene.root)
    lidar.write_bytes(b"\x00" * 27)
    commands = write_commands(tmp_path / "commands", scene, nusc)
    args = ["prepare", "nuscenes", "--root", str(root), "--version", scene.version, "--commands", str(commands)]
    expect_error(
        [*args, "--out", str(tmp_path / "out"), "--lidar"],
        "is not a whole number of 5-float rows",
        tmp_path / "out",
        monkeypatch,
        capsys,
    )
    lidar.unlink()
    expect_error(
        [*args, "--out", str(tmp_path / "out"), "--lidar"],
        "point cloud not found",
        tmp_path / "out",
        monkeypatch,
        capsys,
    )
    # without --lidar the sweep is never read
    assert run_cli([*args, "--out", str(tmp_path / "out")], monkeypatch, capsys)[0] == 0


def test_proposals_replace_gt_candidates_and_get_lidar_cues(tmp_path: Path, nusc, scene: SyntheticNuScenes) -> None:  # type: ignore[no-untyped-def]
    commands = write_commands(tmp_path / "commands", scene, nusc)
    frame = loader.camera_frame(nusc, scene.camera_token)
    car_box = frame.boxes[frame.annotation_tokens.index(scene.annotation_tokens["car_ahead"])].tolist()
    detections = [
        {"bbox": car_box, "class": 0, "score": 0.9},
        {"bbox": [700.0, 20.0, 300.0, 100.0], "class": 1, "score": 0.4},  # the far clutter above the boxes
    ]
    proposals = {"val": {"0": {"command_token": "a" * 32, "centernet": detections}}}
    (tmp_path / "rpn.json").write_text(json.dumps(proposals))
    result = loader.prepare_nuscenes(
        scene.root, tmp_path / "out", commands, version=scene.version, lidar=True, proposals=tmp_path / "rpn.json"
    )
    rows = read_table(result.paths["val"])[0].to_pylist()
    first = rows[0]["candidates"]
    assert [c["source"] for c in first] == ["proposal", "proposal"] and first[0]["score"] == 0.9
    assert first[0]["lidar_points"] == 41
    assert first[0]["lidar_centroid"] == pytest.approx(np.median(scene.placed_points["car_ahead"], axis=0), abs=1e-4)
    expected = loader.lidar_cues_for_boxes(nusc, scene.camera_token, [detections[1]["bbox"]])[1][0]
    assert first[1]["lidar_points"] == expected > 0
    assert rows[1]["candidates"] is None  # no proposals for the second command
