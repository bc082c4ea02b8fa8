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
``camera_extrinsic`` and ``ego_pose``), and the number of candidates whose category group
equals the target's (see :mod:`evaluators.categories`).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from evaluators.arrow import one_array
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
)
POSE_COLUMNS = ("camera_extrinsic", "ego_pose")  # read only when a 3D box is not in the camera frame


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
    expressions: pa.Array
    boxes: np.ndarray  # (n, 4) xywh float64 (a read-only view of the arrow buffer when no row is null)
    width: np.ndarray
    height: np.ndarray
    categories: pa.Array
    distance: np.ndarray  # metres, NaN where unknown
    same_category: np.ndarray  # int64, -1 where candidates are unknown
    tags: list[list[str]] | None = None  # from tags_column, when asked
    tags_column: str | None = None
    dropped_null_targets: int = 0
    warnings: list[str] = field(default_factory=list)
    other_splits: dict[str, Path] = field(default_factory=dict)
    features: Any = None  # evaluators.compute.RowFeatures, computed once by row_features()
    _clusters: Any = field(default=None, repr=False)
    _clusters_lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def __len__(self) -> int:
        return len(self.sample_ids)

    def frame_clusters(self) -> Any:
        """The rows' :class:`~evaluators.bootstrap.Clusters` (frames), built once; a thread that
        asks while another builds them waits for that one."""
        from evaluators.bootstrap import Clusters

        with self._clusters_lock:
            if self._clusters is None:
                self._clusters = Clusters.of(self.frame_codes, self.n_frames)
            return self._clusters


def resolve_data_path(data: str | Path, split: str | None = None, dataset: str | None = None) -> Path:
    """The Parquet file of ``split`` in a prepare output folder, or ``data`` itself when it is a file."""
    from llmrg_data.api import resolve_split_path

    path = Path(data)
    if path.is_dir() and split is None:
        found = sorted(
            str(p.relative_to(path).with_suffix("")) for p in [*path.glob("*.parquet"), *path.glob("*/*.parquet")]
        )
        listing = f" (found: {', '.join(found)})" if found else " (it holds no prepared .parquet files)"
        raise InputError(path, f"is a folder: pass --split to choose the split{listing}")
    return resolve_split_path(path, split, dataset)


def _sibling_splits(path: Path) -> dict[str, Path]:
    return {p.stem: p for p in sorted(path.parent.glob("*.parquet")) if p != path}


def _list_column_to_boxes(column: pa.ChunkedArray | pa.Array, path: Path, ids: pa.Array, name: str) -> np.ndarray:
    """A list<float64> column of 4-boxes as (n, 4), NaN rows where null; InputError on a malformed box.

    Without nulls the result is a read-only view of the arrow buffer (no copy).
    """
    import pyarrow.compute as pc

    from evaluators.arrow import every_list_has, float_view, numbers, valid_mask

    array = one_array(column)
    n = len(array)
    valid = valid_mask(array)
    if every_list_has(array, 4):
        bad = np.zeros(0, dtype=bool)
    else:
        bad = valid & (numbers(pc.list_value_length(array), fill=4.0) != 4)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(path, f"{name} must have 4 numbers", f"row {i} (sample_id {ids[i].as_py()})")
    flat = float_view(pc.list_flatten(array)).reshape(-1, 4)
    if array.null_count:
        values = np.full((n, 4), np.nan)
        values[valid] = flat
    else:
        values = flat
    finite = bool(np.isfinite(flat.min()) and np.isfinite(flat.max())) if len(flat) else True
    if not finite:
        broken = valid & ~np.isfinite(values).all(axis=1)
        i = int(np.flatnonzero(broken)[0])
        raise InputError(path, f"{name} must be 4 finite numbers", f"row {i} (sample_id {ids[i].as_py()})")
    return values


def _quat_matrix(q: list[float]) -> np.ndarray:
    w, x, y, z = q
    norm = np.sqrt(w * w + x * x + y * y + z * z) or 1.0
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _to_camera(center: list[float], frame: str, extrinsic: Any, ego_pose: Any) -> np.ndarray | None:
    """A 3D point in ``frame`` moved into the camera frame, or None when the poses are missing."""
    point = np.asarray(center, dtype=np.float64)
    if frame == "global":
        if not ego_pose or not ego_pose.get("translation") or not ego_pose.get("rotation"):
            return None
        rotation = _quat_matrix(ego_pose["rotation"])
        point = rotation.T @ (point - np.asarray(ego_pose["translation"], dtype=np.float64))
        frame = "ego"
    if frame == "ego":
        if not extrinsic or not extrinsic.get("translation") or not extrinsic.get("rotation"):
            return None
        rotation = _quat_matrix(extrinsic["rotation"])
        return rotation.T @ (point - np.asarray(extrinsic["translation"], dtype=np.float64))
    return None


def _norms(xyz: np.ndarray) -> np.ndarray:
    """‖row‖ of an (n, 3) array, x² + y² + z² summed in the order ``.sum(axis=1)`` sums them."""
    norm = xyz[:, 0] * xyz[:, 0]
    norm += xyz[:, 1] * xyz[:, 1]
    norm += xyz[:, 2] * xyz[:, 2]
    return np.sqrt(norm, out=norm)


def _all_camera(frames: pa.Array) -> bool:
    """True when every 3D box's frame is ``camera`` or null (which means the camera), from the
    dictionary alone when the column was read dictionary-encoded."""
    if frames.null_count == len(frames):
        return True
    if pa.types.is_dictionary(frames.type):
        return frames.dictionary.to_pylist() == ["camera"]
    return False


def target_distance(table: pa.Table, read_poses: Any = None) -> np.ndarray:
    """‖target centre‖ in the camera frame per row (NaN where the 3D box or the poses are unknown).

    ``read_poses``: a function returning the ``camera_extrinsic`` and ``ego_pose`` columns
    (row-aligned with ``table``) when ``table`` lacks them and a box is not in the camera frame.
    """
    import pyarrow.compute as pc

    from evaluators.arrow import every_list_has, float_view, integers, numbers, valid_mask

    n = table.num_rows
    if "target_box_3d" not in table.column_names:
        return np.full(n, np.nan)
    box3d = one_array(table.column("target_box_3d"))
    if box3d.null_count == n:
        return np.full(n, np.nan)
    centers = pc.struct_field(box3d, "center")
    frame_names = pc.struct_field(box3d, "frame")  # read dictionary-encoded by read_prepared
    if not box3d.null_count and every_list_has(centers, 3) and _all_camera(frame_names):
        flat = float_view(pc.list_flatten(centers)).reshape(-1, 3)  # every row: no masks, no gather
        return _norms(flat)
    out = np.full(n, np.nan)
    lengths = numbers(pc.list_value_length(centers), fill=0.0)
    has = (
        (lengths == 3)
        if box3d.null_count == 0 and centers.null_count == 0
        else valid_mask(box3d) & valid_mask(centers) & (lengths == 3)
    )
    encoded = frame_names if pa.types.is_dictionary(frame_names.type) else pc.dictionary_encode(frame_names)
    names = encoded.dictionary.to_pylist()
    codes = integers(encoded.indices, fill=-1) if len(names) else np.full(n, -1, dtype=np.int64)
    camera_codes = [i for i, name in enumerate(names) if name == "camera"] + [-1]  # a null frame is the camera
    camera = has & np.isin(codes, camera_codes)
    if camera.any():
        valid_centers = valid_mask(centers)
        if np.all(lengths[valid_centers] == 3):
            flat = float_view(pc.list_flatten(centers)).reshape(-1, 3)
            if camera.all():  # every row: no gather
                return _norms(flat)
            xyz = np.full((n, 3), np.nan)
            xyz[valid_centers] = flat
            out[camera] = np.sqrt((xyz[camera] ** 2).sum(axis=1))
        else:  # some centres are not 3 numbers: compute the good ones one by one
            center_list = centers.to_pylist()
            for i in np.flatnonzero(camera):
                values = np.asarray([np.nan if v is None else v for v in center_list[i]], dtype=np.float64)
                out[i] = float(np.sqrt((values**2).sum()))
    others = np.flatnonzero(has & ~camera)
    if len(others):
        if read_poses is not None and not any(c in table.column_names for c in POSE_COLUMNS):
            poses = read_poses()
            for name in poses.column_names:
                table = table.append_column(name, poses.column(name))
        ext = table.column("camera_extrinsic").to_pylist() if "camera_extrinsic" in table.column_names else None
        ego = table.column("ego_pose").to_pylist() if "ego_pose" in table.column_names else None
        center_list = centers.to_pylist()
        for i in others:
            frame = names[codes[i]]
            point = _to_camera(center_list[i], frame, ext[i] if ext else None, ego[i] if ego else None)
            if point is not None:
                out[i] = float(np.sqrt((point**2).sum()))
    return out


def same_category_counts(table: pa.Table, target_groups: np.ndarray) -> np.ndarray:
    """Per row: candidates whose category group equals the target's (-1 where candidates are unknown)."""
    import pyarrow.compute as pc

    from evaluators.categories import group_codes

    n = table.num_rows
    out = np.full(n, -1, dtype=np.int64)
    if "candidates" not in table.column_names:
        return out
    candidates = one_array(table.column("candidates"))
    if candidates.null_count == n:
        return out
    from evaluators.arrow import integers, valid_mask

    known = valid_mask(candidates)
    flat = pc.list_flatten(candidates)
    parents = integers(pc.list_parent_indices(candidates))
    groups = group_codes(pc.struct_field(flat, "category"))
    match = groups == target_groups[parents]
    counts = np.bincount(parents[match], minlength=n)
    out[known] = counts[known]
    return out


def _column_tags(table: pa.Table, name: str, path: Path) -> list[list[str]]:
    if name not in table.column_names:
        raise InputError(path, f"has no column {name!r} for the expression tags (--tags-column)")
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
        import re

        return [sorted({t.strip() for t in re.split(r"[,;|]", v) if t.strip()}) if v else [] for v in values]
    raise InputError(path, f"column {name!r} must be list<string> or a comma-separated string, got {kind}")


DICTIONARY_COLUMNS = ("dataset", "split", "expression", "target_category")
NESTED_DICTIONARY_COLUMNS = ("target_box_3d.frame",)


def _plain_type(kind: pa.DataType) -> pa.DataType:
    """``kind`` with every dictionary type (from ``read_dictionary``) replaced by its value type."""
    if pa.types.is_dictionary(kind):
        return kind.value_type
    if pa.types.is_struct(kind):
        return pa.struct([field.with_type(_plain_type(field.type)) for field in kind])
    return kind


def read_prepared(path: Path, columns: tuple[str, ...] | None = None) -> tuple[pa.Table, dict[str, Any]]:
    """:func:`llmrg_data.schema.read_table`'s checks (file, Parquet, schema version) and the column
    types, reading only what the scorer uses (``pq.read_table`` imports pandas; this does not).

    Low-cardinality text columns come back dictionary-encoded (``target_box_3d.frame`` too when
    the file has one row group: arrow cannot read a dictionary inside a struct across several);
    of ``target_box_3d`` only the centre and frame, of ``candidates`` only the category are read.
    The file is memory-mapped.
    """
    import pyarrow.parquet as pq

    from llmrg_data.schema import SCHEMA, SCHEMA_VERSION, provenance_in

    if not path.exists():
        raise InputError(path, "file not found")
    if path.is_dir():
        raise InputError(path, "is a directory, expected a .parquet file")
    try:
        footer = pq.read_metadata(path, memory_map=True)  # read once: metadata, leaves, row groups
        meta = provenance_in(footer.metadata)
    except (pa.ArrowException, OSError) as error:
        raise InputError(path, f"not a readable Parquet file ({error})") from None
    except ValueError:
        raise InputError(path, "has unreadable llmrg_data metadata") from None
    version = meta.get("schema_version")
    if version is None:
        raise InputError(path, "has no llmrg_data metadata: not a file written by llmrg-data prepare")
    if str(version).split(".")[0] != SCHEMA_VERSION.split(".")[0]:
        raise InputError(path, f"schema version {version} is not compatible with {SCHEMA_VERSION}")
    leaves = [footer.schema.column(i).path for i in range(len(footer.schema))]
    as_dictionary = [c for c in DICTIONARY_COLUMNS if c in leaves]
    if footer.num_row_groups == 1:  # arrow reads a dictionary inside a struct from one row group only
        as_dictionary += [c for c in NESTED_DICTIONARY_COLUMNS if c in leaves]
    try:
        handle = pq.ParquetFile(path, metadata=footer, read_dictionary=as_dictionary, memory_map=True)
    except (pa.ArrowException, OSError) as error:
        raise InputError(path, f"not a readable Parquet file ({error})") from None
    schema = handle.schema_arrow
    wanted = [c for c in (columns or schema.names) if c in schema.names]
    for name in wanted:
        stored = _plain_type(schema.field(name).type)  # read_dictionary columns as stored
        if name in SCHEMA.names and not stored.equals(SCHEMA.field(name).type):
            raise InputError(path, f"column {name!r} has type {stored}, expected {SCHEMA.field(name).type}")
    selected: list[str] = []
    for name in wanted:
        if name == "target_box_3d":
            selected += ["target_box_3d.center", "target_box_3d.frame"]
        elif name == "candidates":
            category = [p for p in leaves if p.startswith("candidates.") and p.endswith(".category")]
            selected += category[:1] or ["candidates"]
        else:
            selected.append(name)
    selected = _largest_first(footer, selected)
    try:
        with handle:
            table = handle.read(columns=selected)
    except (pa.ArrowException, OSError) as error:
        raise InputError(path, f"not a readable Parquet file ({error})") from None
    return table, meta


def _largest_first(footer: Any, selected: list[str]) -> list[str]:
    """``selected`` with the costliest columns to decode first: arrow decodes the columns of a
    row group in the order asked, one per thread, so the long ones start first and none is left
    alone at the end. The cost is estimated as a column's decoded bytes plus 10 per value (a
    list of numbers costs more per byte than a string column), from the first row group. Standalone,
    the scorer's columns of a million rows read in 82-85 instead of 88-90 ms."""
    if footer.num_row_groups == 0:
        return selected
    cost: dict[str, int] = {}
    group = footer.row_group(0)
    for c in range(group.num_columns):
        column = group.column(c)
        path = column.path_in_schema
        top = next((name for name in selected if path == name or path.startswith(name + ".")), None)
        if top is not None:
            cost[top] = cost.get(top, 0) + column.total_uncompressed_size + 10 * column.num_values
    return sorted(selected, key=lambda name: -cost.get(name, 0))


def first_sample_ids(path: Path, n: int = 64) -> list[str] | None:
    """The first ``n`` sample ids of a prepared split (one page read), or None when the file is
    unreadable or has no string ``sample_id`` column (then the data thread reports the problem)."""
    import pyarrow.parquet as pq

    try:
        with pq.ParquetFile(path, memory_map=True) as handle:
            batch = next(handle.iter_batches(batch_size=n, columns=["sample_id"]), None)
    except (pa.ArrowException, OSError, KeyError, ValueError):
        return None
    if batch is None or batch.num_columns != 1 or not pa.types.is_string(batch.column(0).type):
        return None  # (a missing column comes back as a batch without columns)
    return batch.column(0).to_pylist()


def warm_expression_tags(path: Path) -> None:
    """Tag the distinct expressions of a prepared split, filling the taxonomy's cache.

    The scorer runs this on a thread beside the reading; any problem with the file is left to
    :func:`load_ground_truth` to report.
    """
    import pyarrow.parquet as pq

    from evaluators.taxonomy import expression_tags

    try:
        with pq.ParquetFile(path, read_dictionary=["expression"]) as handle:
            column = one_array(handle.read(columns=["expression"]).column("expression"))
    except (pa.ArrowException, OSError, KeyError, ValueError):
        return
    texts = column.dictionary if pa.types.is_dictionary(column.type) else column
    for text in texts.to_pylist():
        expression_tags(text)


def load_ground_truth(
    data: str | Path,
    split: str | None = None,
    dataset: str | None = None,
    tags_column: str | None = None,
    sha256: Any = None,
) -> GroundTruth:
    """Read a prepared split for scoring (see the module docstring).

    ``sha256`` may be the file's hash, or a future computing it (hashing runs beside parsing).
    """
    path = resolve_data_path(data, split, dataset)
    table, meta = read_prepared(path, columns=USED_COLUMNS + ((tags_column,) if tags_column else ()))
    from concurrent.futures import ThreadPoolExecutor  # (after the read: the scorer imports pyarrow.compute meanwhile)

    missing = [
        c
        for c in ("sample_id", "frame_id", "expression", "image_width", "image_height", "target_box")
        if c not in table.column_names
    ]
    if missing:
        raise InputError(path, f"missing columns {missing}: not a prepared split")
    n_all = table.num_rows
    if n_all == 0:
        raise InputError(path, "has no rows")
    ids_all = one_array(table.column("sample_id"))
    if ids_all.null_count:
        raise InputError(path, "column 'sample_id' has nulls")
    helper = ThreadPoolExecutor(max_workers=1)  # the frames' clusters beside the checks and the 3D distances
    try:
        return _checked_ground_truth(path, table, meta, ids_all, tags_column, sha256, helper)
    finally:
        helper.shutdown(wait=False)  # (a check that fails does not wait for the frames' clusters)


def _checked_ground_truth(
    path: Path,
    table: pa.Table,
    meta: dict[str, Any],
    ids_all: pa.Array,
    tags_column: str | None,
    sha256: Any,
    helper: Any,
) -> GroundTruth:
    """:func:`load_ground_truth` after the read: the checks and the derived columns (``helper``:
    an executor for the frames' clusters, started before the checks when every row is scored)."""
    import pyarrow.compute as pc

    from evaluators.arrow import all_distinct, bool_array, cluster_codes, numbers
    from evaluators.categories import group_codes
    from llmrg_data.fileio import sha256_file

    n_all = table.num_rows
    early_frames = None
    if not table.column("frame_id").null_count and not table.column("target_box").null_count:
        early_frames = helper.submit(cluster_codes, one_array(table.column("frame_id")))  # every row is scored
    if not all_distinct(ids_all):
        counts = pc.value_counts(ids_all)
        dup = [v["values"] for v in counts.to_pylist() if v["counts"] > 1][0]
        raise InputError(path, f"duplicate sample_id {dup!r}")
    if table.column("frame_id").null_count:
        raise InputError(path, "column 'frame_id' has nulls")
    boxes_all = _list_column_to_boxes(table.column("target_box"), path, ids_all, "target_box")
    has_target = ~np.isnan(boxes_all[:, 0]) if table.column("target_box").null_count else None
    dropped = 0 if has_target is None else int((~has_target).sum())
    warnings: list[str] = []
    if dropped == n_all:
        raise InputError(
            path, f"has no target boxes in any of its {n_all:,} rows (a hidden test split?): nothing to score"
        )
    if dropped:
        warnings.append(f"{dropped:,} of {n_all:,} data rows have no target box and are not scored")
        table = table.filter(bool_array(has_target))
        boxes_all = boxes_all[has_target]
    n = table.num_rows
    ids = one_array(table.column("sample_id"))

    def read_poses() -> pa.Table:
        poses, _ = read_prepared(path, columns=POSE_COLUMNS)
        return poses.filter(bool_array(has_target)) if has_target is not None else poses

    if not (boxes_all[:, 2].min() > 0 and boxes_all[:, 3].min() > 0):
        i = int(np.flatnonzero(~((boxes_all[:, 2:] > 0).all(axis=1)))[0])
        raise InputError(path, "target_box has a non-positive size", f"row {i} (sample_id {ids[i].as_py()})")
    width = numbers(table.column("image_width"))
    height = numbers(table.column("image_height"))
    if not (width.min() > 0 and height.min() > 0):  # NaN (a null size) fails too
        i = int(np.flatnonzero(~((width > 0) & (height > 0)))[0])
        problem = "image size is missing" if np.isnan(width[i]) or np.isnan(height[i]) else "image size is not positive"
        raise InputError(path, problem, f"row {i} (sample_id {ids[i].as_py()})")
    frames = one_array(table.column("frame_id"))
    categories = (
        one_array(table.column("target_category"))
        if "target_category" in table.column_names
        else pa.nulls(n, pa.string())
    )
    frame_future = early_frames if early_frames is not None else helper.submit(cluster_codes, frames)
    distance = target_distance(table, read_poses)
    same_category = same_category_counts(table, group_codes(categories))
    frame_codes, n_frames = frame_future.result()
    split_value = meta.get("split")
    dataset_value = meta.get("dataset")
    if split_value is None and "split" in table.column_names:
        values = pc.unique(table.column("split")).to_pylist()
        split_value = values[0] if len(values) == 1 else None
    tags = _column_tags(table, tags_column, path) if tags_column else None
    return GroundTruth(
        path=path,
        sha256=sha256_file(path) if sha256 is None else (sha256 if isinstance(sha256, str) else sha256.result()),
        meta=meta,
        split=split_value,
        dataset=dataset_value,
        sample_ids=ids,
        frame_ids=frames,
        frame_codes=frame_codes,
        n_frames=n_frames,
        expressions=one_array(table.column("expression")),
        boxes=boxes_all,
        width=width,
        height=height,
        categories=categories,
        distance=distance,
        same_category=same_category,
        tags=tags,
        tags_column=tags_column,
        dropped_null_targets=dropped,
        warnings=warnings,
        other_splits=_sibling_splits(path),
    )
