"""Box conventions and IoU, cross-checked against pycocotools."""

from __future__ import annotations

import numpy as np
import pytest
from pycocotools import mask as coco_mask

from llmrg_data.boxes import (
    box_center_xywh,
    iou_matrix_xywh,
    iou_xywh,
    outside_image_xywh,
    xywh_to_xyxy,
    xyxy_to_xywh,
)


def test_xywh_xyxy_round_trip() -> None:
    boxes = np.array([[10.0, 20.0, 30.0, 40.0], [0.5, 0.25, 1.0, 2.0]])
    assert xywh_to_xyxy(boxes).tolist() == [[10, 20, 40, 60], [0.5, 0.25, 1.5, 2.25]]
    np.testing.assert_allclose(xyxy_to_xywh(xywh_to_xyxy(boxes)), boxes)


def test_iou_known_values() -> None:
    assert iou_xywh([0, 0, 10, 10], [0, 0, 10, 10])[0] == 1.0
    assert iou_xywh([0, 0, 10, 10], [10, 0, 10, 10])[0] == 0.0  # touching edges
    assert iou_xywh([0, 0, 10, 10], [5, 0, 10, 10])[0] == pytest.approx(50 / 150)
    assert iou_xywh([0, 0, 0, 10], [0, 0, 0, 10])[0] == 0.0  # degenerate


def test_iou_matches_pycocotools_on_random_boxes() -> None:
    rng = np.random.default_rng(0)
    pred = np.column_stack(
        [rng.uniform(0, 1500, 500), rng.uniform(0, 800, 500), rng.uniform(1, 300, 500), rng.uniform(1, 200, 500)]
    )
    target = np.column_stack(
        [rng.uniform(0, 1500, 500), rng.uniform(0, 800, 500), rng.uniform(1, 300, 500), rng.uniform(1, 200, 500)]
    )
    target[:100] = pred[:100] + rng.normal(0, 5, (100, 4)).clip(-0.5, 0.5)
    ours = iou_xywh(pred, target)
    theirs = np.array([coco_mask.iou([p.tolist()], [t.tolist()], [0])[0][0] for p, t in zip(pred, target)])
    np.testing.assert_allclose(ours, theirs, atol=1e-12)
    full = coco_mask.iou(pred[:20].tolist(), target[:30].tolist(), [0] * 30)
    np.testing.assert_allclose(iou_matrix_xywh(pred[:20], target[:30]), full, atol=1e-12)


def test_centre_and_outside() -> None:
    assert box_center_xywh([10, 20, 30, 40]).tolist() == [[25, 40]]
    flags = outside_image_xywh([[0, 0, 10, 10], [95, 0, 10, 10], [-1, 5, 3, 3]], 100, 100)
    assert flags.tolist() == [False, True, True]


def test_bad_shape_is_rejected() -> None:
    with pytest.raises(ValueError, match="shape"):
        iou_xywh([[0, 0, 1]], [[0, 0, 1]])


def test_one_box_rule_for_data_runner_and_scorer() -> None:
    from llmrg_data.boxes import ABSURD_PX, box_problem, valid_boxes

    boxes = [[0, 0, 10, 10], [0, 0, 0, 10], [np.nan, 0, 1, 1], [0, 0, ABSURD_PX + 1, 1], [5, 5, 4, 9]]
    assert valid_boxes(boxes).tolist() == [True, False, False, False, False][:4] + [True]
    assert valid_boxes([[5, 5, 4, 9]], "xyxy").tolist() == [False]  # as corners: x2 = 4 < x1 = 5
    assert box_problem([0, 0, 10, 10]) is None
    assert box_problem([0, 0, 0, 10]) == "has non-positive size w=0, h=10"
    assert box_problem([0, 0, 3e7, 1]).startswith("has a coordinate beyond 100000 px")  # the scorer's limit too
    assert box_problem([1, 2, 3]) == "must be 4 numbers [x, y, w, h], got [1, 2, 3]"
    huge = [0, 0, 10**400, 1]  # an integer beyond float64 (JSON allows it): absurd, not a crash
    assert box_problem(huge) == f"has a coordinate beyond 100000 px (boxes are pixels, never rescaled), got {huge!r}"
    assert box_problem([0, 0, float("inf"), 1]) == "must be 4 finite numbers, got [0, 0, inf, 1]"
