"""llmrg_data.geometry against the nuScenes devkit (pyquaternion, view_points, Box, export rule)."""

from __future__ import annotations

import numpy as np
import pytest

from llmrg_data import geometry, quaternions

# The devkit is no dependency (it pins numpy < 2): where it is importable these tests also compare
# with it directly; everywhere its numbers come from the oracle file (tests/llmrg_data/test_nuscenes_oracle.py).
try:
    import pyquaternion
    from nuscenes.utils import data_classes, geometry_utils
except ImportError:
    pyquaternion = geometry_utils = data_classes = None
needs_devkit = pytest.mark.skipif(
    geometry_utils is None, reason="nuscenes-devkit not importable here (the oracle tests cover it)"
)

K = np.array([[1266.417, 0.0, 816.267], [0.0, 1266.417, 491.507], [0.0, 0.0, 1.0]])
W, H = 1600, 900


def random_quaternions(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


@needs_devkit
def test_quaternion_to_matrix_matches_pyquaternion() -> None:
    rng = np.random.default_rng(1)
    quats = random_quaternions(rng, 20)
    ours = quaternions.quaternion_to_matrix(quats)
    for q, matrix in zip(quats, ours):
        np.testing.assert_allclose(matrix, pyquaternion.Quaternion(q).rotation_matrix, atol=1e-12)
    # unnormalised input is normalised first
    np.testing.assert_allclose(quaternions.quaternion_to_matrix(quats[0] * 3.0), ours[0], atol=1e-12)
    with pytest.raises(ValueError, match="zero or non-finite"):
        quaternions.quaternion_to_matrix([0, 0, 0, 0])


@needs_devkit
def test_quaternion_product_matches_pyquaternion() -> None:
    rng = np.random.default_rng(2)
    a, b = random_quaternions(rng, 2)
    expected = (pyquaternion.Quaternion(a) * pyquaternion.Quaternion(b)).elements
    np.testing.assert_allclose(quaternions.quaternion_multiply(a, b), expected, atol=1e-12)
    np.testing.assert_allclose(quaternions.quaternion_conjugate(a), pyquaternion.Quaternion(a).inverse.elements)


@needs_devkit
@pytest.mark.parametrize("inverse", [False, True])
def test_pose_matrix_matches_devkit_transform_matrix(inverse: bool) -> None:
    rng = np.random.default_rng(3)
    q = random_quaternions(rng, 1)[0]
    t = rng.normal(size=3) * 100
    expected = geometry_utils.transform_matrix(t, pyquaternion.Quaternion(q), inverse=inverse)
    np.testing.assert_allclose(geometry.pose_matrix(t, q, inverse=inverse), expected, atol=1e-10)


@needs_devkit
def test_view_points_matches_devkit() -> None:
    rng = np.random.default_rng(4)
    points = rng.uniform(-20, 20, size=(3, 50))
    points[2] = np.abs(points[2]) + 1
    for view, normalize in ((K, True), (np.hstack([K, np.ones((3, 1))]), False)):
        expected = geometry_utils.view_points(points, view, normalize=normalize)
        np.testing.assert_allclose(geometry.view_points(points, view, normalize), expected, atol=1e-9)
    uv = geometry.project_to_image(points.T, K)
    np.testing.assert_allclose(uv, geometry_utils.view_points(points, K, True)[:2].T, atol=1e-9)
    np.testing.assert_allclose(geometry.backproject(uv, points[2], K), points.T, atol=1e-9)


@needs_devkit
def test_box_corners_and_transform_match_devkit_box() -> None:
    rng = np.random.default_rng(5)
    centers = rng.normal(size=(6, 3)) * 10
    sizes = rng.uniform(0.5, 5, size=(6, 3))
    quats = random_quaternions(rng, 6)
    ours = geometry.box_corners(centers, sizes, quats)
    pose_t, pose_q = rng.normal(size=3) * 50, random_quaternions(rng, 1)[0]
    matrix = geometry.pose_matrix(pose_t, pose_q, inverse=True)
    moved_c, moved_q = geometry.transform_boxes(matrix, quaternions.quaternion_conjugate(pose_q), centers, quats)
    for i in range(6):
        box = data_classes.Box(centers[i], sizes[i], pyquaternion.Quaternion(quats[i]))
        np.testing.assert_allclose(ours[i], box.corners().T, atol=1e-10)
        box.translate(-pose_t)
        box.rotate(pyquaternion.Quaternion(pose_q).inverse)
        np.testing.assert_allclose(moved_c[i], box.center, atol=1e-9)
        np.testing.assert_allclose(
            quaternions.quaternion_to_matrix(moved_q[i]), box.orientation.rotation_matrix, atol=1e-10
        )
        assert moved_q[i][0] >= 0


def _devkit_rule(corners: np.ndarray) -> np.ndarray | None:
    """nuScenes' export_2d_annotations_as_json rule, computed with shapely as the devkit does."""
    export = pytest.importorskip("nuscenes.scripts.export_2d_annotations_as_json")
    front = corners[corners[:, 2] > 0]
    if len(front) == 0:
        return None
    coords = export.post_process_coords(geometry_utils.view_points(front.T, K, True).T[:, :2].tolist(), (W, H))
    if coords is None:
        return None
    x1, y1, x2, y2 = coords
    return np.array([x1, y1, x2 - x1, y2 - y1])


@needs_devkit
def test_2d_box_rule_equals_the_devkit_export_rule_on_random_boxes() -> None:
    rng = np.random.default_rng(6)
    checked = clipped = crossing = 0
    for _ in range(300):
        center = np.array([rng.uniform(-15, 15), rng.uniform(-2, 3), rng.uniform(-4, 20)])
        corners = geometry.box_corners(center, rng.uniform(0.5, 6, size=3), random_quaternions(rng, 1))[0]
        ours = geometry.box_2d_from_corners(corners, K, W, H)
        try:
            expected = _devkit_rule(corners)
        except AttributeError:  # shapely's intersection degenerated to a line/point: the devkit crashes
            continue
        if expected is None or expected[2] <= 0 or expected[3] <= 0:
            assert ours is None
            continue
        assert ours is not None
        np.testing.assert_allclose(ours, expected, atol=1e-6)
        checked += 1
        clipped += bool(ours[0] == 0 or ours[1] == 0 or ours[0] + ours[2] == W or ours[1] + ours[3] == H)
        crossing += bool((corners[:, 2] <= 0).any())
    assert checked > 100 and clipped > 10 and crossing > 5


def test_2d_box_rule_cases() -> None:
    # wholly inside: the bounds of the projected corners
    corners = geometry.box_corners([0, 0, 10], [2, 2, 2], [1, 0, 0, 0])[0]
    uv = geometry.project_to_image(corners, K)
    box = geometry.box_2d_from_corners(corners, K, W, H)
    np.testing.assert_allclose(box, [*uv.min(0), *(uv.max(0) - uv.min(0))])
    # cut by the left border: starts at x = 0
    corners = geometry.box_corners([-7, 0, 10], [2, 4, 2], [1, 0, 0, 0])[0]
    box = geometry.box_2d_from_corners(corners, K, W, H)
    assert box is not None and box[0] == 0.0 and 0 < box[2] < W
    # crossing the image plane: only the in-front corners count
    corners = geometry.box_corners([1.5, 0, 0.5], [2, 2, 5], [1, 0, 0, 0])[0]  # z from -2 to 3 (h along z)
    front = corners[corners[:, 2] > 0]
    box = geometry.box_2d_from_corners(corners, K, W, H)
    uv = geometry.project_to_image(front, K)
    assert box is not None
    assert box[0] == pytest.approx(max(uv[:, 0].min(), 0)) and box[0] + box[2] == pytest.approx(min(uv[:, 0].max(), W))
    # wholly behind, and off to the side
    assert geometry.box_2d_from_corners(geometry.box_corners([0, 0, -10], [2, 2, 2], [1, 0, 0, 0])[0], K, W, H) is None
    assert geometry.box_2d_from_corners(geometry.box_corners([60, 0, 5], [2, 2, 2], [1, 0, 0, 0])[0], K, W, H) is None
    boxes = geometry.project_boxes_2d(np.stack([corners, corners + [0, 0, -40]]), K, W, H)
    assert not np.isnan(boxes[0]).any() and np.isnan(boxes[1]).all()


def test_points_in_boxes_and_lidar_cues() -> None:
    uv = np.array([[10.0, 10.0], [20.0, 20.0], [15.0, 15.0], [100.0, 100.0], [15.0, 15.0]])
    points = np.array([[1.0, 1, 5], [2, 2, 6], [3, 3, 7], [4, 4, 8], [9, 9, 0.5]])
    boxes = np.array([[10.0, 10, 10, 10], [90, 90, 5, 5], [np.nan] * 4])
    inside = geometry.points_in_boxes_2d(uv, boxes)
    assert inside.tolist() == [
        [True, True, True, False, True],  # borders included
        [False, False, False, False, False],
        [False, False, False, False, False],
    ]
    centroids, counts = geometry.lidar_cues(points, uv, boxes, min_depth=1.0)
    assert counts.tolist() == [3, 0, 0]  # the 0.5 m point is dropped
    np.testing.assert_allclose(centroids[0], [2, 2, 6])
    assert np.isnan(centroids[1:]).all()
    assert geometry.in_image_mask(np.array([[0.5, 5], [1.5, 5], [5, 898.5]]), W, H, margin=1.0).tolist() == [
        False,
        True,
        True,
    ]
