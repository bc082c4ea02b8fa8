"""The project's nuScenes reader and geometry against nuscenes-devkit 1.2.0's own numbers.

The devkit pins numpy < 2, so it runs in its own environment: ``bash tests/nuscenes_oracle/build.sh``
(what .ci/run does) computes its values on the synthetic nuScenes into ``.cache/nuscenes-oracle.json``
(or ``$LLMRG_NUSCENES_ORACLE``). Here the same fixture is written again (its sha256 must match) and
read by :class:`NuScenesTables`: ``get_boxes`` for key and non-key frames, ``get_sample_data``,
the export script's ``get_2d_boxes`` and ``map_pointcloud_to_image``.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pytest

from llmrg_data import geometry, quaternions
from llmrg_data.loaders.nuscenes_frames import camera_frame, frame_lidar_points
from llmrg_data.loaders.nuscenes_synthetic import SyntheticNuScenes, write_synthetic_nuscenes
from llmrg_data.loaders.nuscenes_tables import NuScenesTables

REPO = Path(__file__).resolve().parents[2]
ORACLE = Path(os.environ.get("LLMRG_NUSCENES_ORACLE", REPO / ".cache" / "nuscenes-oracle.json"))


@pytest.fixture(scope="module")
def oracle() -> dict:
    if not ORACLE.is_file():
        pytest.skip(f"devkit oracle {ORACLE} not found: run `bash tests/nuscenes_oracle/build.sh` (.ci/run does)")
    return json.loads(ORACLE.read_text())


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory, oracle: dict) -> SyntheticNuScenes:
    scene = write_synthetic_nuscenes(tmp_path_factory.mktemp("oracle") / "nusc")
    for name, digest in oracle["sha256"].items():
        assert hashlib.sha256((scene.root / name).read_bytes()).hexdigest() == digest, (
            f"{name} differs from the fixture the oracle was computed on: rebuild it (tests/nuscenes_oracle/build.sh)"
        )
    return scene


@pytest.fixture(scope="module")
def tables(scene: SyntheticNuScenes, oracle: dict) -> NuScenesTables:
    return NuScenesTables.read(scene.root, scene.version, list(oracle["frames"]), lidar=True)


def test_the_oracle_covers_key_and_non_key_frames(oracle: dict, scene: SyntheticNuScenes) -> None:
    kinds = [frame["is_key_frame"] for frame in oracle["frames"].values()]
    assert kinds.count(False) == len(scene.non_key_camera_tokens) == 3 and kinds.count(True) == 2
    assert oracle["numpy"].startswith("1.")


def test_get_boxes_key_and_non_key_frames(oracle: dict, tables: NuScenesTables) -> None:
    interpolated = 0
    for token, expected in oracle["frames"].items():
        boxes = tables.boxes(token)
        assert boxes.tokens == [b["token"] for b in expected["get_boxes"]], token
        assert boxes.categories == [b["name"] for b in expected["get_boxes"]]
        np.testing.assert_allclose(boxes.centers, [b["center"] for b in expected["get_boxes"]], atol=1e-9, rtol=0)
        np.testing.assert_allclose(boxes.sizes, [b["wlh"] for b in expected["get_boxes"]], atol=0, rtol=0)
        np.testing.assert_allclose(boxes.rotations, [b["rotation"] for b in expected["get_boxes"]], atol=1e-12)
        if not expected["is_key_frame"]:
            stored = [tables.get("sample_annotation", t)["translation"] for t in boxes.tokens]
            interpolated += int(np.sum(np.any(np.abs(boxes.centers - stored) > 1e-3, axis=1)))
    assert interpolated >= 8  # the non-key frames really moved the boxes


def test_camera_frame_equals_get_sample_data(oracle: dict, tables: NuScenesTables) -> None:
    for token, expected in oracle["frames"].items():
        frame = camera_frame(tables, token)
        by_token = {b["token"]: b for b in expected["camera_boxes"]}
        assert frame.annotation_tokens == list(by_token)
        for index, annotation in enumerate(frame.annotation_tokens):
            box = by_token[annotation]
            np.testing.assert_allclose(frame.centers[index], box["center"], atol=1e-6, rtol=0)
            # one sign convention (w >= 0); the devkit's quaternion is the same rotation up to sign
            devkit_q = quaternions.positive_w(box["rotation"])
            np.testing.assert_allclose(frame.rotations[index], devkit_q, atol=1e-9)
            assert frame.rotations[index][0] >= 0
            corners = geometry.box_corners(frame.centers[index], frame.sizes[index], frame.rotations[index])[0]
            np.testing.assert_allclose(corners, box["corners"], atol=1e-6, rtol=0)
            if box["box_2d"] is None:
                assert np.isnan(frame.boxes[index]).all(), annotation
            else:
                x1, y1, x2, y2 = box["box_2d"]
                np.testing.assert_allclose(frame.boxes[index], [x1, y1, x2 - x1, y2 - y1], atol=1e-6, rtol=0)


def test_boxes_equal_the_export_scripts_get_2d_boxes(oracle: dict, tables: NuScenesTables) -> None:
    checked = 0
    for token, expected in oracle["frames"].items():
        if not expected["is_key_frame"]:
            continue
        frame = camera_frame(tables, token)
        visible = {frame.annotation_tokens[i]: b for i, b in enumerate(frame.boxes) if not np.isnan(b[0])}
        assert set(visible) == {r["token"] for r in expected["get_2d_boxes"]}
        for record in expected["get_2d_boxes"]:
            x1, y1, x2, y2 = record["bbox_corners"]
            np.testing.assert_allclose(visible[record["token"]], [x1, y1, x2 - x1, y2 - y1], atol=1e-6, rtol=0)
            checked += 1
    assert checked >= 5


def test_candidates_include_what_get_sample_data_any_drops(oracle: dict, scene: SyntheticNuScenes, tables) -> None:  # type: ignore[no-untyped-def]
    """The documented candidate rule: the crossing truck has a 2D box but get_sample_data(ANY) drops it."""
    expected = oracle["frames"][scene.camera_token]
    frame = camera_frame(tables, scene.camera_token)
    candidates = {t for t, b in zip(frame.annotation_tokens, frame.boxes) if not np.isnan(b[0])}
    truck = scene.annotation_tokens["crossing_truck"]
    assert truck in candidates and truck not in expected["visible_any"]
    assert set(expected["visible_any"]) < candidates


def test_lidar_points_are_the_devkits_selection(oracle: dict, scene: SyntheticNuScenes, tables) -> None:  # type: ignore[no-untyped-def]
    frames = 0
    for token, expected in oracle["frames"].items():
        if "lidar" not in expected:
            continue
        lidar = expected["lidar"]
        points_cam, uv = frame_lidar_points(tables, token)
        assert len(uv) == len(lidar["devkit_uv"]) == len(lidar["replay_indices"]) > 50
        np.testing.assert_allclose(uv, lidar["replay_uv"], atol=1e-6, rtol=0)  # float64 replay of the chain
        np.testing.assert_allclose(points_cam, lidar["replay_xyz"], atol=1e-6, rtol=0)
        np.testing.assert_allclose(uv, lidar["devkit_uv"], atol=0.05, rtol=0)  # the devkit computes in float32
        np.testing.assert_allclose(points_cam[:, 2], lidar["devkit_depths"], atol=1e-3, rtol=0)
        frames += 1
    assert frames == 4


def test_points_inside_the_margin_are_dropped_as_the_devkit_does(oracle: dict, scene, tables) -> None:  # type: ignore[no-untyped-def]
    _, uv = frame_lidar_points(tables, scene.camera_token)
    margin_uv = geometry.project_to_image(
        scene.margin_points,
        tables.get("calibrated_sensor", tables.get("sample_data", scene.camera_token)["calibrated_sensor_token"])[
            "camera_intrinsic"
        ],
    )
    inside_margin = ~geometry.in_image_mask(margin_uv, 1600, 900, margin=1.0)
    assert inside_margin.sum() == 5 and (~inside_margin).sum() == 3
    for pixel, dropped in zip(margin_uv, inside_margin):
        kept = np.any(np.all(np.abs(uv - pixel) < 1e-3, axis=1))
        assert kept != dropped, pixel
    assert len(uv) == len(oracle["frames"][scene.camera_token]["lidar"]["devkit_uv"])


def test_export_rule_on_random_boxes(oracle: dict) -> None:
    """The export script's rule on 2,000 random boxes: wholly inside, cut by a border, crossing the image plane."""
    data = oracle["random_boxes"]
    corners = np.array(data["corners"])
    ours = geometry.project_boxes_2d(corners, data["intrinsic"], *data["size"])
    kinds = {"inside": 0, "clipped": 0, "crossing": 0, "none": 0}
    for box, expected, box_corners in zip(ours, data["box_2d"], corners):
        if expected is None or expected[2] <= expected[0] or expected[3] <= expected[1]:
            assert np.isnan(box).all(), expected
            kinds["none"] += 1
            continue
        x1, y1, x2, y2 = expected
        np.testing.assert_allclose(box, [x1, y1, x2 - x1, y2 - y1], atol=1e-6, rtol=0)
        kinds["crossing" if (box_corners[:, 2] <= 0).any() else "clipped" if x1 == 0 or y1 == 0 else "inside"] += 1
    assert min(kinds.values()) > 50, kinds


def test_geometry_equals_pyquaternion_and_the_devkit_helpers(oracle: dict) -> None:
    """Rotation matrices, products, slerp (pyquaternion), transform_matrix, view_points, Box.corners."""
    g = {k: np.array(v) if k != "amounts" else v for k, v in oracle["geometry"].items()}
    np.testing.assert_allclose(quaternions.quaternion_to_matrix(g["quaternions"]), g["rotation_matrix"], atol=1e-12)
    np.testing.assert_allclose(quaternions.quaternion_multiply(g["quaternions"], g["others"]), g["product"], atol=1e-12)
    for t, q, forward, inverse in zip(g["translations"], g["quaternions"], g["transform"], g["transform_inverse"]):
        np.testing.assert_allclose(geometry.pose_matrix(t, q), forward, atol=1e-9)
        np.testing.assert_allclose(geometry.pose_matrix(t, q, inverse=True), inverse, atol=1e-9)
    np.testing.assert_allclose(geometry.view_points(g["points"], g["view"], True), g["view_points"], atol=1e-9)
    corners = geometry.box_corners(g["translations"], g["sizes"], g["quaternions"])
    np.testing.assert_allclose(corners, g["corners"], atol=1e-9)
    for a, b, amount, expected in zip(g["quaternions"], g["others"], g["amounts"], g["slerp"]):
        np.testing.assert_allclose(quaternions.quaternion_slerp(a, b, amount), expected, atol=1e-12)
