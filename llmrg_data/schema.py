"""The shared table: one row per referring expression, as a typed pyarrow schema.

Every loader writes it, every method and the scorer read it. The schema version and the
provenance travel in the Parquet key-value metadata (key ``llmrg_data``), and the Hugging Face
``datasets`` features travel under the key ``huggingface``, so a file is self-describing and
loads typed with pandas, pyarrow and ``datasets.load_dataset("parquet", ...)`` alike.

    table = rows_to_table(rows)                       # list of dicts -> typed pyarrow.Table
    validate_table(table, source="val.parquet")       # raises InputError on the first problem
    write_table(table, path, provenance)              # atomic write, metadata attached
    table, meta = read_table(path)                    # typed table and its provenance
    table, meta = read_columns(path, ["sample_id", "candidates"], fields={"candidates": ["category"]})

Candidates (ground-truth objects, region proposals, detections) are a nested list column
``candidates`` on each row, so a row is self-contained; frames with several expressions repeat
their candidates (Talk2Car: 64 proposals per command, about 2x duplication at worst).
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from llmrg_data.boxes import box_problem, valid_boxes
from llmrg_data.errors import InputError
from llmrg_data.fileio import atomic_path
from llmrg_data.metadata import METADATA_KEY, provenance_in, read_metadata  # noqa: F401 - re-exported
from llmrg_data.version import __version__

SCHEMA_VERSION = "1.2"
# Nullable columns added after 1.0: files written before them read with those columns null.
ADDED_COLUMNS = {"1.1": ("lidar_path", "lidar_to_camera"), "1.2": ("expression_types",)}
HF_METADATA_KEY = b"huggingface"

_float_list = pa.list_(pa.float64())

POSE_TYPE = pa.struct([("translation", _float_list), ("rotation", _float_list)])

BOX3D_TYPE = pa.struct(
    [
        ("center", _float_list),  # x, y, z in metres
        ("size", _float_list),  # w, l, h in metres (nuScenes order)
        ("rotation", _float_list),  # quaternion w, x, y, z
        ("frame", pa.string()),  # "camera" (Talk2Car), "ego", "global"
    ]
)

CANDIDATE_TYPE = pa.struct(
    [
        ("id", pa.string()),
        ("category", pa.string()),
        ("box", _float_list),  # xywh float pixels
        ("score", pa.float64()),
        ("source", pa.string()),  # "gt", "proposal", "detection"
        ("center_3d", _float_list),  # camera frame, metres
        ("size_3d", _float_list),
        ("rotation_3d", _float_list),
        ("distance", pa.float64()),  # |center_3d| in metres
        ("visibility", pa.string()),
        ("lidar_centroid", _float_list),  # median of LiDAR points in the box, camera frame
        ("lidar_points", pa.int32()),
        ("is_target", pa.bool_()),
    ]
)

ATTRIBUTES_TYPE = pa.struct(
    [
        ("color", pa.string()),
        ("action", pa.string()),
        ("location", pa.string()),
        ("description", pa.string()),
        ("category", pa.string()),
        ("box", _float_list),
    ]
)

# (name, type, nullable, meaning) — the README's schema table is written from this list.
COLUMNS: list[tuple[str, pa.DataType, bool, str]] = [
    ("sample_id", pa.string(), False, "unique id of the expression (Talk2Car: command_token)"),
    ("dataset", pa.string(), False, "talk2car, talk2car-nuscenes, robot, demo, ..."),
    ("split", pa.string(), False, "train, val, test, ..."),
    ("expression", pa.string(), False, "the referring expression / command text"),
    ("frame_id", pa.string(), False, "the image/frame (Talk2Car: sample_token); expressions cluster on it"),
    ("scene_id", pa.string(), True, "the scene or recording (Talk2Car: scene_token)"),
    ("image_path", pa.string(), True, "image path relative to the data root"),
    ("image_width", pa.int32(), False, "image width in pixels"),
    ("image_height", pa.int32(), False, "image height in pixels"),
    ("target_box", _float_list, True, "[x, y, w, h] float pixels, top-left origin; null where hidden"),
    ("target_category", pa.string(), True, "category of the referred object (nuScenes name for Talk2Car)"),
    ("target_id", pa.string(), True, "id of the referred object (Talk2Car: box_token)"),
    (
        "target_box_3d",
        BOX3D_TYPE,
        True,
        "centre xyz, size wlh, rotation wxyz (sign chosen so w >= 0, as candidates' rotation_3d) and the frame they are in",
    ),
    ("camera_intrinsic", pa.list_(_float_list), True, "3x3 camera matrix, row-major"),
    ("camera_extrinsic", POSE_TYPE, True, "sensor -> ego pose (translation xyz, rotation wxyz)"),
    ("ego_pose", POSE_TYPE, True, "ego -> global pose at the image timestamp"),
    ("timestamp", pa.int64(), True, "capture time in microseconds"),
    ("depth_path", pa.string(), True, "depth image path relative to the data root"),
    ("lidar_path", pa.string(), True, "LiDAR sweep of the frame (nuScenes .pcd.bin) relative to the data root"),
    ("lidar_to_camera", pa.list_(_float_list), True, "4x4 LiDAR -> camera transform at the image time, row-major"),
    ("candidates", pa.list_(CANDIDATE_TYPE), True, "candidate objects of the frame (see CANDIDATE_FIELDS)"),
    ("target_attributes", ATTRIBUTES_TYPE, True, "annotated attributes of the target (Talk2Car-Expr)"),
    ("expression_tags", pa.list_(pa.string()), True, "expression-type tags given by the data (optional)"),
    (
        "expression_types",
        pa.list_(pa.string()),
        True,
        "the taxonomy's expression types, written by prepare (vocabulary: the metadata's expression_types)",
    ),
]

SCHEMA = pa.schema([pa.field(name, dtype, nullable=nullable) for name, dtype, nullable, _ in COLUMNS])
COLUMN_NAMES = [name for name, *_ in COLUMNS]

CANDIDATE_FIELDS: list[tuple[str, str]] = [
    ("id", "candidate id, unique within the row"),
    ("category", "category name (detector label or dataset category)"),
    ("box", "[x, y, w, h] float pixels"),
    ("score", "detector/proposal score, null for ground truth"),
    ("source", "gt, proposal or detection"),
    ("center_3d", "3D centre in the camera frame (m), nullable"),
    ("size_3d", "w, l, h (m), nullable"),
    (
        "rotation_3d",
        "quaternion w, x, y, z in the camera frame, sign chosen so w >= 0 (q and -q: one rotation), nullable",
    ),
    ("distance", "distance of the 3D centre from the camera (m), nullable"),
    ("visibility", "visibility level (nuScenes: v0-40 ... v80-100), nullable"),
    ("lidar_centroid", "per-axis median of the LiDAR points inside the box, camera frame, nullable"),
    ("lidar_points", "number of LiDAR points inside the box, nullable"),
    ("is_target", "true for the referred object when it is known"),
]


def rows_to_table(rows: Sequence[Mapping[str, Any]]) -> pa.Table:
    """Build a typed table from row dicts; missing keys become null, unknown keys are an error."""
    columns: dict[str, list[Any]] = {name: [] for name in COLUMN_NAMES}
    for index, row in enumerate(rows):
        unknown = set(row) - set(columns)
        if unknown:
            raise ValueError(f"row {index}: unknown columns {sorted(unknown)}")
        for name in COLUMN_NAMES:
            columns[name].append(row.get(name))
    arrays = [pa.array(columns[field.name], type=field.type) for field in SCHEMA]
    return pa.Table.from_arrays(arrays, schema=SCHEMA)


def _record(table: pa.Table, index: int) -> str:
    sample_ids = table.column("sample_id")
    return f"row {index} (sample_id {sample_ids[index].as_py()})"


def validate_table(table: pa.Table, source: str | Path = "<table>") -> None:
    """Check ``table`` against the shared schema; raise :class:`InputError` on the first problem.

    Checks the columns and their types, non-null required fields, unique ``sample_id``,
    4-number finite boxes with positive size, 3x3 intrinsics, and candidate ids unique per row.
    """
    missing = [name for name in COLUMN_NAMES if name not in table.column_names]
    if missing:
        raise InputError(source, f"missing columns {missing} (schema {SCHEMA_VERSION})")
    for field in SCHEMA:
        actual = table.schema.field(field.name).type
        if not actual.equals(field.type):
            raise InputError(source, f"column {field.name!r} has type {actual}, expected {field.type}")
        if not field.nullable and table.column(field.name).null_count:
            index = table.column(field.name).is_null().to_pylist().index(True)
            raise InputError(source, f"column {field.name!r} is null", _record(table, index))
    _check_unique_ids(table, source)
    widths = table.column("image_width").to_numpy(zero_copy_only=False)
    heights = table.column("image_height").to_numpy(zero_copy_only=False)
    bad_size = np.flatnonzero((widths <= 0) | (heights <= 0))
    if bad_size.size:
        index = int(bad_size[0])
        raise InputError(source, f"image size {widths[index]}x{heights[index]} is not positive", _record(table, index))
    boxes = table.column("target_box").combine_chunks()
    bad_box = _first_bad_box(boxes)
    if bad_box is not None:
        problem = box_problem(boxes[bad_box].as_py())
        raise InputError(source, f"target_box {problem}", _record(table, bad_box))
    intrinsics = table.column("camera_intrinsic").combine_chunks()
    outer = pc.fill_null(pc.list_value_length(intrinsics), 3).to_numpy(zero_copy_only=False)
    inner_parents = pc.list_parent_indices(intrinsics).to_numpy(zero_copy_only=False)
    inner_lengths = pc.fill_null(pc.list_value_length(intrinsics.flatten()), 0).to_numpy(zero_copy_only=False)
    bad_rows = set(np.flatnonzero(outer != 3).tolist()) | set(inner_parents[inner_lengths != 3].tolist())
    if bad_rows:
        raise InputError(source, "camera_intrinsic is not 3x3", _record(table, min(bad_rows)))
    _check_candidates(table, source)


def _check_unique_ids(table: pa.Table, source: str | Path) -> None:
    sample_ids = table.column("sample_id")
    if pc.count_distinct(sample_ids).as_py() == len(sample_ids):
        return
    seen: set[str] = set()
    for index, sample_id in enumerate(sample_ids.to_pylist()):
        if sample_id in seen:
            raise InputError(source, f"duplicate sample_id {sample_id!r}", f"row {index}")
        seen.add(sample_id)


def _first_bad_box(boxes: pa.ListArray) -> int | None:
    """Index of the first non-null list that is not a valid xywh box (vectorised), or None."""
    lengths = pc.list_value_length(boxes).to_numpy(zero_copy_only=False)  # NaN where the box is null
    present = ~np.isnan(lengths) if lengths.dtype.kind == "f" else np.ones(len(lengths), bool)
    wrong_length = np.flatnonzero(present & (np.nan_to_num(lengths, nan=4) != 4))
    if wrong_length.size:
        return int(wrong_length[0])
    rows = np.flatnonzero(present)
    if not rows.size:
        return None
    values = pc.fill_null(pc.list_flatten(boxes), float("nan")).to_numpy(zero_copy_only=False).reshape(-1, 4)
    hits = np.flatnonzero(~valid_boxes(values))
    return int(rows[hits[0]]) if hits.size else None


def _check_candidates(table: pa.Table, source: str | Path) -> None:
    candidates = table.column("candidates").combine_chunks()
    flat = pc.list_flatten(candidates)
    if len(flat) == 0:
        return
    parents = pc.list_parent_indices(candidates).to_numpy(zero_copy_only=False)
    keys = pc.binary_join_element_wise(pc.cast(pa.array(parents), pa.string()), flat.field("id"), "\x00")
    if pc.count_distinct(keys).as_py() != len(keys) or flat.field("id").null_count:
        for index, row in enumerate(candidates.to_pylist()):
            ids = [c["id"] for c in row or []]
            if len(set(ids)) != len(ids) or None in ids:
                raise InputError(source, "candidate ids are not unique", _record(table, index))
    boxes = flat.field("box")
    bad: int | None
    if boxes.null_count:
        bad = int(np.flatnonzero(boxes.is_null().to_numpy(zero_copy_only=False))[0])
    else:
        bad = _first_bad_box(boxes)
    if bad is not None:
        row = int(parents[bad])
        candidate = flat[bad].as_py()
        problem = box_problem(candidate["box"])
        raise InputError(source, f"candidate {candidate['id']!r} box {problem}", _record(table, row))


def _hf_feature(dtype: pa.DataType) -> dict[str, Any]:
    """The Hugging Face ``datasets`` feature dict for an arrow type (the subset we use)."""
    if pa.types.is_struct(dtype):
        return {dtype.field(i).name: _hf_feature(dtype.field(i).type) for i in range(dtype.num_fields)}
    if pa.types.is_list(dtype):
        return {"feature": _hf_feature(dtype.value_type), "_type": "List"}
    names = {
        pa.string(): "string",
        pa.int32(): "int32",
        pa.int64(): "int64",
        pa.float64(): "float64",
        pa.bool_(): "bool",
    }
    return {"dtype": names[dtype], "_type": "Value"}


def hf_features() -> dict[str, Any]:
    """The ``datasets`` features of :data:`SCHEMA`, as stored under the ``huggingface`` key."""
    return {field.name: _hf_feature(field.type) for field in SCHEMA}


def provenance(
    dataset: str,
    split: str,
    sources: Iterable[Mapping[str, str]],
    options: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The provenance record stored in each file: schema/toolkit versions, source files with sha256."""
    return {
        "schema_version": SCHEMA_VERSION,
        "toolkit": "llmrg-data",
        "toolkit_version": __version__,
        "dataset": dataset,
        "split": split,
        "sources": [dict(source) for source in sources],
        "options": dict(options or {}),
    }


def with_metadata(table: pa.Table, meta: Mapping[str, Any]) -> pa.Table:
    """Attach the provenance and the Hugging Face features to the table's schema metadata."""
    metadata = dict(table.schema.metadata or {})
    metadata[METADATA_KEY] = json.dumps(meta, sort_keys=True).encode()
    metadata[HF_METADATA_KEY] = json.dumps({"info": {"features": hf_features()}}).encode()
    return table.replace_schema_metadata(metadata)


def with_expression_types(table: pa.Table, meta: Mapping[str, Any]) -> tuple[pa.Table, dict[str, Any]]:
    """``table`` with the taxonomy's tags of every expression in ``expression_types`` (in the
    vocabulary of the data, :func:`llmrg_data.taxonomy.vocabulary_for_dataset`) and ``meta`` with
    that vocabulary's name under ``expression_types``, so scoring need not tag them again."""
    from llmrg_data.taxonomy import tag_column, vocabulary_for_dataset

    name = vocabulary_for_dataset(meta.get("dataset"), meta)
    index = table.schema.get_field_index("expression_types")
    column = tag_column(table.column("expression"), name)
    return table.set_column(index, SCHEMA.field("expression_types"), column), {**meta, "expression_types": name}


def write_table(table: pa.Table, path: str | Path, meta: Mapping[str, Any]) -> Path:
    """Validate and write ``table`` to ``path`` atomically, with its metadata and the expressions'
    types (:func:`with_expression_types`). Returns the path."""
    path = Path(path)
    if "expression_types" in table.column_names and "expression" in table.column_names:
        table, meta = with_expression_types(table, meta)
    validate_table(table, source=path)
    table = with_metadata(table, meta)
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression="zstd")
    return path


def check_parquet_path(path: Path) -> None:
    """InputError unless ``path`` exists and is a file (not a folder)."""
    if not path.exists():
        raise InputError(path, "file not found")
    if path.is_dir():
        raise InputError(path, "is a directory, expected a .parquet file")


def check_schema_version(path: Path, meta: Mapping[str, Any]) -> None:
    """InputError unless ``meta`` (a prepared file's provenance) has a schema version compatible with ours."""
    version = meta.get("schema_version")
    if version is None:
        raise InputError(path, "has no llmrg_data metadata: not a file written by llmrg-data prepare")
    if str(version).split(".")[0] != SCHEMA_VERSION.split(".")[0]:
        raise InputError(path, f"schema version {version} is not compatible with {SCHEMA_VERSION}")


def read_table(path: str | Path, validate: bool = True) -> tuple[pa.Table, dict[str, Any]]:
    """Read a prepared Parquet file; check its schema version and (optionally) its rows."""
    path = Path(path)
    check_parquet_path(path)
    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError) as error:
        raise InputError(path, f"not a readable Parquet file ({error})") from None
    meta = read_metadata(path)
    check_schema_version(path, meta)
    table = _with_added_columns(table)
    if validate:
        validate_table(table.select(COLUMN_NAMES) if set(COLUMN_NAMES) <= set(table.column_names) else table, path)
    return table, meta


def read_columns(
    path: Path,
    columns: Sequence[str],
    fields: Mapping[str, Sequence[str]] | None = None,
    as_dictionary: Sequence[str] = (),
) -> tuple[pa.Table, dict[str, Any]]:
    """Only ``columns`` of a prepared Parquet file (those it has), with :func:`read_table`'s checks of
    the file, its schema version and each column's type, and its provenance.

    ``fields``: of a struct or list-of-struct column, only these fields (``{"candidates":
    ["category"]}``: the rest of the candidates is most of the file); ``as_dictionary``: text
    columns read dictionary-encoded (few distinct texts: no hashing of every row)."""
    check_parquet_path(path)
    try:
        handle = pq.ParquetFile(path)
        meta = provenance_in(handle.schema_arrow.metadata)
    except (pa.ArrowException, OSError) as error:
        raise InputError(path, f"not a readable Parquet file ({error})") from None
    except ValueError:
        raise InputError(path, "has unreadable llmrg_data metadata") from None
    check_schema_version(path, meta)
    schema = handle.schema_arrow
    wanted = [c for c in columns if c in schema.names]
    for name in wanted:
        if name in SCHEMA.names and not schema.field(name).type.equals(SCHEMA.field(name).type):
            raise InputError(
                path, f"column {name!r} has type {schema.field(name).type}, expected {SCHEMA.field(name).type}"
            )
    handle.close()
    handle = pq.ParquetFile(path, read_dictionary=[c for c in as_dictionary if c in wanted])
    leaves = [handle.schema.column(i).path for i in range(len(handle.schema))]
    selected: list[str] = []
    for name in wanted:
        chosen = (fields or {}).get(name)
        if not chosen:
            selected.append(name)
        # each field by its own path: "target_box_3d.center", or "candidates.list.element.category" in a list
        for field_name in chosen or ():
            marker = f".{field_name}"
            paths = [leaf for leaf in leaves if leaf.startswith(f"{name}.") and marker in leaf[len(name) :]]
            selected += [paths[0][: paths[0].index(marker, len(name)) + len(marker)]] if paths else []
    try:
        with handle:
            return handle.read(columns=selected), meta
    except (pa.ArrowException, OSError) as error:
        raise InputError(path, f"not a readable Parquet file ({error})") from None


def _with_added_columns(table: pa.Table) -> pa.Table:
    """``table`` with the columns of later minor versions (:data:`ADDED_COLUMNS`) added as nulls where absent."""
    for names in ADDED_COLUMNS.values():
        for name in names:
            if name not in table.column_names:
                table = table.append_column(SCHEMA.field(name), pa.nulls(len(table), SCHEMA.field(name).type))
    return table
