"""Box conventions and IoU, as plain functions over numpy arrays.

The toolkit's one box convention is ``[x, y, w, h]`` in float pixels with a top-left origin
(``xywh``), as in Talk2Car's ``2d_box`` and COCO. ``xyxy`` is ``[x1, y1, x2, y2]`` with
``x2 = x + w``. A box of zero width or height is degenerate and has IoU 0 with everything.

    xyxy = xywh_to_xyxy(boxes)          # (N, 4) -> (N, 4)
    ious = iou_xywh(pred, target)       # row-wise IoU of two (N, 4) arrays
    matrix = iou_matrix_xywh(a, b)      # (N, 4) x (M, 4) -> (N, M)
    valid_boxes(boxes)                  # (N,) bool: the one validity rule, for data and predictions alike
    finite, within, positive = box_rule(boxes)   # its parts, per value and per row (to name what fails)
    box_problem([1, 2, 0, 4])           # "has non-positive size w=0, h=4" (None for a valid box)

A valid box has 4 finite numbers, none beyond ``ABSURD_PX`` pixels from the origin (no camera
image is that wide: a larger coordinate is a unit or scale bug; boxes are never rescaled), and a
positive size (``w > 0`` and ``h > 0``; as ``xyxy``: ``x2 > x1`` and ``y2 > y1``). The prepared
data (:mod:`llmrg_data.schema`), the method runner and the scorer all check this rule.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
BOX_FORMATS = ("xywh", "xyxy")  # the box formats a predictions file may use (xyxy is converted on reading)
ABSURD_PX = 1e5  # no camera image is 100,000 px wide: a larger coordinate is a unit or scale bug


def box_rule(
    boxes: npt.ArrayLike, box_format: str = "xywh"
) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
    """The box rule's parts for an (N, 4) array: (N, 4) finite values, (N, 4) values within
    ``ABSURD_PX`` (a NaN or an infinity is not), (N,) positive size (``xyxy``: x2 > x1, y2 > y1)."""
    array = as_boxes(boxes)
    with np.errstate(invalid="ignore"):
        within = np.abs(array) <= ABSURD_PX
        if box_format == "xyxy":
            positive = (array[:, 2] > array[:, 0]) & (array[:, 3] > array[:, 1])
        else:
            positive = (array[:, 2] > 0) & (array[:, 3] > 0)
    return np.isfinite(array), within, positive


def valid_boxes(boxes: npt.ArrayLike, box_format: str = "xywh") -> npt.NDArray[np.bool_]:
    """The box rule (see the module docstring) per row of an (N, 4) array: a NaN or an infinity fails."""
    _, within, positive = box_rule(boxes, box_format)
    return within.all(axis=1) & positive


def box_problem(box: Any) -> str | None:
    """Why ``box`` (one xywh box as read from a file) breaks the box rule, or None: the message
    follows the field's name (``target_box has non-positive size w=0, h=4``)."""
    if not isinstance(box, (list, tuple)) or len(box) != 4:
        return f"must be 4 numbers [x, y, w, h], got {box!r}"
    numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in box)
    # (an int is finite however large; beyond float64 math.isfinite raises on it, and the next rule calls it absurd)
    if not numbers or any(isinstance(v, float) and not math.isfinite(v) for v in box):
        return f"must be 4 finite numbers, got {box!r}"
    if any(abs(v) > ABSURD_PX for v in box):
        return f"has a coordinate beyond {ABSURD_PX:g} px (boxes are pixels, never rescaled), got {box!r}"
    if box[2] <= 0 or box[3] <= 0:
        return f"has non-positive size w={box[2]}, h={box[3]}"
    return None


def as_boxes(boxes: npt.ArrayLike) -> FloatArray:
    """``boxes`` as a float64 (N, 4) array; a single box becomes (1, 4)."""
    array = np.asarray(boxes, dtype=np.float64)
    if array.ndim == 1:
        array = array.reshape(1, -1)
    if array.ndim != 2 or array.shape[1] != 4:
        raise ValueError(f"expected boxes of shape (N, 4), got {array.shape}")
    return array


def xywh_to_xyxy(boxes: npt.ArrayLike) -> FloatArray:
    """``[x, y, w, h]`` -> ``[x1, y1, x2, y2]``."""
    array = as_boxes(boxes).copy()
    array[:, 2] += array[:, 0]
    array[:, 3] += array[:, 1]
    return array


def xyxy_to_xywh(boxes: npt.ArrayLike) -> FloatArray:
    """``[x1, y1, x2, y2]`` -> ``[x, y, w, h]``."""
    array = as_boxes(boxes).copy()
    array[:, 2] -= array[:, 0]
    array[:, 3] -= array[:, 1]
    return array


def box_center_xywh(boxes: npt.ArrayLike) -> FloatArray:
    """Centres ``(x + w/2, y + h/2)`` of (N, 4) xywh boxes, shape (N, 2)."""
    array = as_boxes(boxes)
    return array[:, :2] + array[:, 2:] / 2.0


def iou_xywh(pred: npt.ArrayLike, target: npt.ArrayLike) -> FloatArray:
    """Row-wise IoU of two (N, 4) xywh arrays (no pairing across rows): the toolkit's one IoU.

    Talk2Car ``eval.py``'s arithmetic exactly (its ``jaccard``: corners ``x + w``, areas from the
    corners, the union clipped at 1e-7), which equals pycocotools' ``iou`` for boxes to rounding;
    continuous coordinates, no +1 pixel convention. Degenerate boxes have IoU 0.
    """
    a = as_boxes(pred)
    b = as_boxes(target)
    if a.shape != b.shape:
        raise ValueError(f"shape mismatch: {a.shape} vs {b.shape}")
    ax1, ay1, bx1, by1 = a[:, 0] + a[:, 2], a[:, 1] + a[:, 3], b[:, 0] + b[:, 2], b[:, 1] + b[:, 3]
    inter = np.clip(np.minimum(ax1, bx1) - np.maximum(a[:, 0], b[:, 0]), 0.0, None)
    inter *= np.clip(np.minimum(ay1, by1) - np.maximum(a[:, 1], b[:, 1]), 0.0, None)
    union = (ax1 - a[:, 0]) * (ay1 - a[:, 1]) + (bx1 - b[:, 0]) * (by1 - b[:, 1]) - inter
    return inter / np.clip(union, 1e-7, None)


def iou_matrix_xywh(a: npt.ArrayLike, b: npt.ArrayLike) -> FloatArray:
    """IoU of every box in ``a`` (N, 4) with every box in ``b`` (M, 4): an (N, M) array."""
    boxes_a = as_boxes(a)[:, None, :]
    boxes_b = as_boxes(b)[None, :, :]
    ix = np.minimum(boxes_a[..., 0] + boxes_a[..., 2], boxes_b[..., 0] + boxes_b[..., 2]) - np.maximum(
        boxes_a[..., 0], boxes_b[..., 0]
    )
    iy = np.minimum(boxes_a[..., 1] + boxes_a[..., 3], boxes_b[..., 1] + boxes_b[..., 3]) - np.maximum(
        boxes_a[..., 1], boxes_b[..., 1]
    )
    inter = np.clip(ix, 0.0, None) * np.clip(iy, 0.0, None)
    union = boxes_a[..., 2] * boxes_a[..., 3] + boxes_b[..., 2] * boxes_b[..., 3] - inter
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(union > 0, inter / union, 0.0)


def outside_image_xywh(boxes: npt.ArrayLike, width: npt.ArrayLike, height: npt.ArrayLike) -> npt.NDArray[np.bool_]:
    """True where a box extends past any image border (partly or wholly outside)."""
    array = as_boxes(boxes)
    w = np.asarray(width, dtype=np.float64)
    h = np.asarray(height, dtype=np.float64)
    return (array[:, 0] < 0) | (array[:, 1] < 0) | (array[:, 0] + array[:, 2] > w) | (array[:, 1] + array[:, 3] > h)
