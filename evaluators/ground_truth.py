"""The ground truth the scorer needs, read from a prepared split.

    gt = load_ground_truth("prepared/", split="test")        # a prepare output folder + split
    gt = load_ground_truth("prepared/talk2car/test.parquet")  # or the file itself
    gt.sample_ids, gt.frame_codes, gt.boxes, gt.expressions, gt.categories, gt.distance, ...

Only the columns the scorer uses are read and checked (vectorised): unique non-null
``sample_id``, non-null ``frame_id``, positive image sizes, target boxes of 4 finite numbers
with positive size. Rows without a target box (a hidden test split) cannot be scored: they are
left out with a warning, and a split with none at all is an error.

Derived per row: the target's distance ``‖center‖`` in the camera frame (from
``target_box_3d``; ``ego`` and ``global`` frames are moved into the camera frame with
``camera_extrinsic`` and ``ego_pose``), and the number of candidates whose breakdown group
equals the target's (:func:`llmrg_data.categories.group_codes`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from llmrg_data.api import resolve_split_path
from llmrg_data.arrow import bool_array, box_values, float_view, integers, numbers, one_array, valid_mask
from llmrg_data.errors import InputError

USED_COLUMNS = (
    "sample_id",
    "dataset",
    "split",
    "expression",
    "frame_id",
    "image_width",
    "image_height",
    "target_box",
    "target_category",
    "target_box_3d",
    "candidates",
    "expression_tags",
    "expression_types",
)
POSE_COLUMNS = ("camera_extrinsic", "ego_pose")  # read only when a 3D box is not in the camera frame
READ_FIELDS = {"target_box_3d": ("center", "frame"), "candidates": ("category",)}  # of these, only what is used
AS_DICTIONARY = ("dataset", "split", "expression", "target_category")  # few distinct texts: read encoded
REQUIRED_COLUMNS = ("sample_id", "frame_id", "expression", "image_width", "image_height", "target_box")


@dataclass
class GroundTruth:
    """The scored rows of a prepared split (rows without a target box already left out)."""

    path: Path
    sha256: str
    meta: dict[str, Any]
    split: str | None
    dataset: str | None
    sample_ids: pa.Array
    frame_ids: pa.Array
    frame_codes: np.ndarray  # int64 cluster index per row (frames)
    n_frames: int
    expressions: pa.Array  # dictionary-encoded
    boxes: np.ndarray  # (n, 4) xywh float64
    width: np.ndarray
    height: np.ndarray
    categories: pa.Array  # dictionary-encoded, or nulls
    distance: np.ndarray  # metres, NaN where unknown
    same_category: np.ndarray  # int64, -1 where candidates are unknown
    tags: list[list[str]] | None = None  # from tags_column, when asked
    tags_column: str | None = None
    data_tags: list[list[str] | None] | None = None  # the data's own expression_tags column, where it has one
    expression_types: pa.Array | None = None  # the taxonomy's tags stored by prepare (every row), where present
    expression_types_vocabulary: str | None = None  # the vocabulary they were computed in
    category_groups: dict[str, str] | None = None  # the metadata's {category name: group}, where it has them
    dropped_null_targets: int = 0
    warnings: list[str] = field(default_factory=list)
    other_splits: dict[str, Path] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.sample_ids)


def _row(ids: pa.Array, i: int) -> str:
    return f"row {i} (sample_id {ids[i].as_py()})"


def _boxes(column: pa.ChunkedArray, path: Path, ids: pa.Array, name: str) -> np.ndarray:
    """A list<float64> column of 4-boxes as (n, 4), NaN rows where null; InputError on a malformed box."""
    import pyarrow.compute as pc

    array = one_array(column)
    valid = valid_mask(array)
    lengths = numbers(pc.list_value_length(array), fill=4.0)
    if np.any(lengths != 4):
        raise InputError(path, f"{name} must have 4 numbers", _row(ids, int(np.flatnonzero(lengths != 4)[0])))
    values = box_values(array)
    if not np.isfinite(values).all():  # (a null row is NaN too: only then are the rows looked at)
        broken = valid & ~np.isfinite(values).all(axis=1)
        if broken.any():
            raise InputError(path, f"{name} must be 4 finite numbers", _row(ids, int(np.flatnonzero(broken)[0])))
    return values


def _to_camera(center: list[float], frame: str, extrinsic: Any, ego_pose: Any) -> np.ndarray | None:
    """A 3D point in ``frame`` moved into the camera frame, or None when the poses are missing."""
    from llmrg_data.quaternions import quaternion_to_matrix

    point = np.asarray(center, dtype=np.float64)
    for pose, pose_frame in ((ego_pose, "global"), (extrinsic, "ego")):
        if frame != pose_frame:
            continue
        if not pose or not pose.get("translation") or not pose.get("rotation"):
            return None
        try:
            rotation = quaternion_to_matrix(pose["rotation"])
        except ValueError:  # a zero quaternion: no rotation is known
            return None
        point = rotation.T @ (point - np.asarray(pose["translation"], dtype=np.float64))
        frame = "ego" if pose_frame == "global" else "camera"
    return point if frame == "camera" else None


def target_distance(table: pa.Table) -> np.ndarray:
    """‖target centre‖ in the camera frame per row (NaN where the 3D box or the poses are unknown)."""
    import pyarrow.compute as pc

    n = table.num_rows
    out = np.full(n, np.nan)
    if "target_box_3d" not in table.column_names or table.column("target_box_3d").null_count == n:
        return out
    box3d = one_array(table.column("target_box_3d"))
    centers = pc.struct_field(box3d, "center")
    frames = pc.unique(pc.struct_field(box3d, "frame")).to_pylist()
    in_camera = all(frame in (None, "camera") for frame in frames)  # a null frame is the camera
    every_row = not box3d.null_count and not centers.null_count
    if in_camera and every_row and np.all(numbers(pc.list_value_length(centers)) == 3):  # no loop over rows
        x, y, z = float_view(pc.list_flatten(centers)).reshape(-1, 3).T
        return np.sqrt(x**2 + y**2 + z**2)  # (= the sum over axis 1 to the last digit, without its slow 3-wide rows)
    boxes = box3d.to_pylist()
    extrinsics = table.column("camera_extrinsic").to_pylist() if "camera_extrinsic" in table.column_names else None
    poses = table.column("ego_pose").to_pylist() if "ego_pose" in table.column_names else None
    for i, box in enumerate(boxes):
        center = (box or {}).get("center")
        if not center or len(center) != 3:
            continue
        frame = box.get("frame") or "camera"
        if frame == "camera":
            values = np.asarray([np.nan if v is None else v for v in center], dtype=np.float64)
            out[i] = float(np.sqrt((values**2).sum()))
            continue
        point = _to_camera(center, frame, extrinsics[i] if extrinsics else None, poses[i] if poses else None)
        if point is not None:
            out[i] = float(np.sqrt((point**2).sum()))
    return out


def same_category_counts(
    table: pa.Table, target_groups: np.ndarray, groups: dict[str, str] | None = None
) -> np.ndarray:
    """Per row: candidates whose breakdown group equals the target's (-1 where candidates are
    unknown); ``groups``: the capture's own (:func:`llmrg_data.categories.group_codes`)."""
    import pyarrow.compute as pc

    from llmrg_data.categories import group_codes

    n = table.num_rows
    out = np.full(n, -1, dtype=np.int64)
    if "candidates" not in table.column_names or table.column("candidates").null_count == n:
        return out
    candidates = one_array(table.column("candidates"))
    known = valid_mask(candidates)
    parents = integers(pc.list_parent_indices(candidates))
    candidate_groups, _ = group_codes(pc.struct_field(pc.list_flatten(candidates), "category"), groups)
    counts = np.bincount(parents[candidate_groups == target_groups[parents]], minlength=n)
    out[known] = counts[known]
    return out


def _column_tags(table: pa.Table, name: str, path: Path) -> list[list[str]]:
    if name not in table.column_names:
        raise InputError(path, f"has no column {name!r} for the expression tags (tags_column=)")
    column = table.column(name)
    kind = column.type
    if pa.types.is_dictionary(kind):  # dictionary-encoded strings (pandas' category) are strings
        column = column.cast(kind.value_type)
    elif (pa.types.is_list(kind) or pa.types.is_large_list(kind)) and pa.types.is_dictionary(kind.value_type):
        list_of = pa.list_ if pa.types.is_list(kind) else pa.large_list
        column = column.cast(list_of(kind.value_type.value_type))
    kind = column.type
    values = column.to_pylist()
    if pa.types.is_list(kind) or pa.types.is_large_list(kind):
        if not (pa.types.is_string(kind.value_type) or pa.types.is_large_string(kind.value_type)):
            raise InputError(path, f"column {name!r} must hold strings, got {kind}")
        return [sorted({t.strip() for t in v if t and t.strip()}) if v else [] for v in values]
    if pa.types.is_string(kind) or pa.types.is_large_string(kind):
        return [sorted({t.strip() for t in re.split(r"[,;|]", v) if t.strip()}) if v else [] for v in values]
    raise InputError(path, f"column {name!r} must be list<string> or a comma-separated string, got {kind}")


def _single_value(table: pa.Table, name: str) -> str | None:
    import pyarrow.compute as pc

    if name not in table.column_names:
        return None
    values = pc.unique(table.column(name)).to_pylist()
    return values[0] if len(values) == 1 else None


def load_ground_truth(
    data: str | Path, split: str | None = None, dataset: str | None = None, tags_column: str | None = None
) -> GroundTruth:
    """Read and check a prepared split for scoring (see the module docstring)."""
    return read_ground_truth(resolve_split_path(data, split, dataset), tags_column)


def read_ground_truth(path: Path, tags_column: str | None = None) -> GroundTruth:
    """:func:`load_ground_truth` of a data file already resolved (:func:`llmrg_data.api.resolve_split_path`)."""
    import pyarrow.compute as pc

    from llmrg_data.categories import group_codes
    from llmrg_data.fileio import sha256_file
    from llmrg_data.schema import read_columns

    extra = (tags_column,) if tags_column and tags_column not in USED_COLUMNS else ()
    table, meta = read_columns(path, USED_COLUMNS + extra, READ_FIELDS, AS_DICTIONARY)
    missing = [c for c in REQUIRED_COLUMNS if c not in table.column_names]
    if missing:
        raise InputError(path, f"missing columns {missing}: not a prepared split")
    n_all = table.num_rows
    if n_all == 0:
        raise InputError(path, "has no rows")
    ids = one_array(table.column("sample_id"))
    if ids.null_count:
        raise InputError(path, "column 'sample_id' has nulls")
    if len(pc.unique(ids)) != n_all:
        dup = next(v["values"] for v in pc.value_counts(ids).to_pylist() if v["counts"] > 1)
        raise InputError(path, f"duplicate sample_id {dup!r}")
    if table.column("frame_id").null_count:
        raise InputError(path, "column 'frame_id' has nulls")
    boxes = _boxes(table.column("target_box"), path, ids, "target_box")
    has_target = ~np.isnan(boxes[:, 0])
    dropped = int((~has_target).sum())
    own_tags = "expression_tags" in table.column_names and table.column("expression_tags").null_count < n_all
    stored_types = "expression_types" in table.column_names and not table.column("expression_types").null_count
    warnings: list[str] = []
    if dropped == n_all:
        raise InputError(
            path, f"has no target boxes in any of its {n_all:,} rows (a hidden test split?): nothing to score"
        )
    if dropped:
        warnings.append(f"{dropped:,} of {n_all:,} data rows have no target box and are not scored")
        table, boxes = table.filter(bool_array(has_target)), boxes[has_target]
        ids = one_array(table.column("sample_id"))
    if not (boxes[:, 2:] > 0).all():
        i = int(np.flatnonzero(~((boxes[:, 2:] > 0).all(axis=1)))[0])
        raise InputError(path, "target_box has a non-positive size", _row(ids, i))
    width = numbers(table.column("image_width"))  # a null size is NaN
    height = numbers(table.column("image_height"))
    if not ((width > 0) & (height > 0)).all():
        i = int(np.flatnonzero(~((width > 0) & (height > 0)))[0])
        problem = "image size is missing" if np.isnan(width[i]) or np.isnan(height[i]) else "image size is not positive"
        raise InputError(path, problem, _row(ids, i))
    n = table.num_rows
    categories = (
        one_array(table.column("target_category"))
        if "target_category" in table.column_names
        else pa.nulls(n, pa.string())
    )
    own_groups = meta.get("category_groups")  # a robot capture's own {category name: group}, or None
    groups = {str(k): str(v) for k, v in own_groups.items()} if isinstance(own_groups, dict) and own_groups else None
    frames = one_array(table.column("frame_id"))
    encoded = pc.dictionary_encode(frames)  # frames numbered in order of first appearance
    if "target_box_3d" in table.column_names:
        box_frames = pc.unique(pc.struct_field(table.column("target_box_3d"), "frame")).to_pylist()
        if any(frame not in (None, "camera") for frame in box_frames):  # poses needed: read them too
            poses, _ = read_columns(path, POSE_COLUMNS)
            poses = poses.filter(bool_array(has_target)) if dropped else poses
            for name in poses.column_names:
                table = table.append_column(name, poses.column(name))
    return GroundTruth(
        path=path,
        sha256=sha256_file(path),
        meta=meta,
        split=meta.get("split") or _single_value(table, "split"),
        dataset=meta.get("dataset"),
        sample_ids=ids,
        frame_ids=frames,
        frame_codes=integers(encoded.indices),
        n_frames=len(encoded.dictionary),
        expressions=one_array(table.column("expression")),
        boxes=boxes,
        width=width,
        height=height,
        categories=categories,
        distance=target_distance(table),
        same_category=same_category_counts(table, group_codes(categories, groups)[0], groups),
        tags=_column_tags(table, tags_column, path) if tags_column else None,
        tags_column=tags_column,
        data_tags=table.column("expression_tags").to_pylist() if own_tags else None,
        expression_types=one_array(table.column("expression_types")) if stored_types else None,
        expression_types_vocabulary=meta.get("expression_types") if stored_types else None,
        category_groups=groups,
        dropped_null_targets=dropped,
        warnings=warnings,
        other_splits={p.stem: p for p in sorted(path.parent.glob("*.parquet")) if p != path},
    )
