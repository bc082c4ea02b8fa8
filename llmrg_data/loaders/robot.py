"""Robot capture folders -> the shared schema (dataset ``robot``).

    result = prepare_robot(capture_dir, out)      # OUT/robot/{split}.parquet for every split present
    result.paths["test"], result.summaries["test"].with_depth

A capture folder is what a lab produces with common tools (docs/robot.md has the full layout)::

    CAPTURE/
      annotations.json     COCO: images, annotations (bbox xywh px), categories (CVAT / Label Studio export)
      expressions.jsonl    {"expression": ..., "image": FILE_NAME or IMAGE_ID, "target_annotation_id": ID}
      images/              the RGB frames named by the COCO file_name
      depth/               optional 16-bit PNGs, same relative name with .png: depth in mm (0 = no reading)
      cameras.json         optional {"NAME": {"intrinsic": 3x3, "extrinsic": {"translation", "rotation"}}}
      poses.jsonl          optional {"image", "timestamp" (us), "translation", "rotation"}: robot -> world
      capture.json         optional {"name", "split", "depth_scale" (m per unit, default 0.001),
                           "category_groups" {COCO name: group}, "taxonomy" (expression-type vocabulary)}

Rows: one per expression; candidates are the image's COCO annotations (``source="gt"``, id = the
annotation id), the target is ``target_annotation_id``. Where an image has depth and intrinsics,
each candidate's ``center_3d`` is the box centre's ray at the median valid depth inside the box
(pixels whose centres lie in the box), in the camera frame, with its ``distance``; the target's
centre is also its ``target_box_3d`` (centre only, camera frame), so the scorer's distance
buckets come from depth. The category groups of the scorer's breakdown are the COCO file's
categories, each its own group, unless a mapping (``category_groups=`` or capture.json's
``category_groups``, e.g. {"mug": "cup"}) names others; they are stored in the metadata as
``category_groups`` {COCO name: group}. capture.json's ``taxonomy`` picks the vocabulary of the
expression types (default: the tabletop vocabulary for dataset ``robot``).

Every reference is checked before anything is written; each broken one is one InputError
naming the file and the record.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from llmrg_data import geometry
from llmrg_data.errors import InputError
from llmrg_data.fileio import sha256_file
from llmrg_data.loaders.images import image_size
from llmrg_data.loaders.robot_files import (
    ANNOTATIONS,
    BOX_TOLERANCE,
    DEFAULT_DEPTH_SCALE,
    check_category_groups,
    image_ref,
    read_cameras,
    read_capture,
    read_coco,
    read_depth,
    read_jsonl,
    read_pose,
)
from llmrg_data.loaders.talk2car import PrepareResult, SplitSummary
from llmrg_data.schema import provenance, rows_to_table, validate_table, write_table

__all__ = ["BOX_TOLERANCE", "box_pixel_ranges", "depth_center", "prepare_robot", "read_coco", "read_depth"]

DATASET = "robot"
DEFAULT_SPLIT = "test"
EXPRESSIONS = "expressions.jsonl"
CAMERAS = "cameras.json"
POSES = "poses.jsonl"
CAPTURE = "capture.json"

ProgressCallback = Callable[[str, int, int], None]


@dataclass
class RobotSplitSummary(SplitSummary):
    """The usual counts plus how many candidates got a 3D centre from depth."""

    with_depth: int = 0
    without_depth_reading: int = 0


def box_pixel_ranges(box: npt.ArrayLike) -> tuple[int, int, int, int]:
    """Row and column ranges ``(r0, r1, c0, c1)`` of the pixels whose centres lie in an xywh box."""
    x, y, w, h = (float(v) for v in np.asarray(box, dtype=np.float64).reshape(4))
    c0, c1 = math.ceil(x - 0.5), math.floor(x + w - 0.5) + 1
    r0, r1 = math.ceil(y - 0.5), math.floor(y + h - 0.5) + 1
    return max(r0, 0), max(r1, 0), max(c0, 0), max(c1, 0)


def depth_center(
    depth: npt.NDArray[np.float64], box: npt.ArrayLike, intrinsic: npt.ArrayLike
) -> npt.NDArray[np.float64] | None:
    """Camera-frame centre of a box: its centre pixel's ray at the median valid depth (m) inside it."""
    r0, r1, c0, c1 = box_pixel_ranges(box)
    values = depth[r0:r1, c0:c1]
    values = values[values > 0]
    if values.size == 0:
        return None
    x, y, w, h = (float(v) for v in np.asarray(box, dtype=np.float64).reshape(4))
    return geometry.backproject([[x + w / 2.0, y + h / 2.0]], [float(np.median(values))], intrinsic)[0]


def prepare_robot(
    root: str | Path,
    out: str | Path,
    on_progress: ProgressCallback | None = None,
    category_groups: Mapping[str, str] | None = None,
) -> PrepareResult:
    """Prepare a robot capture folder into ``OUT/robot/{split}.parquet`` (atomic, all checked first).

    ``category_groups`` maps COCO category names to the groups of the scorer's category breakdown
    (it replaces capture.json's ``category_groups``); a category it does not name is its own group.
    """
    root = Path(root)
    if not root.is_dir():
        raise InputError(root, "capture folder not found" if not root.exists() else "is not a folder")
    for name in (ANNOTATIONS, EXPRESSIONS):
        if not (root / name).is_file():
            raise InputError(
                root / name, "file not found (a capture folder needs annotations.json and expressions.jsonl)"
            )
    capture = read_capture(root / CAPTURE)
    capture_name = capture.get("name") or root.resolve().name
    default_split = capture.get("split", DEFAULT_SPLIT)
    depth_scale = float(capture.get("depth_scale", DEFAULT_DEPTH_SCALE))
    coco_path = root / ANNOTATIONS
    coco = read_coco(coco_path)
    categories = {c["id"]: str(c["name"]) for c in coco.dataset["categories"]}
    groups = _category_groups(categories.values(), category_groups, capture, root / CAPTURE)
    by_name = {image["file_name"]: image_id for image_id, image in coco.imgs.items()}
    cameras = read_cameras(root / CAMERAS) if (root / CAMERAS).is_file() else {}
    sources = [{"name": ANNOTATIONS, "sha256": sha256_file(coco_path)}]
    for name in (EXPRESSIONS, CAMERAS, POSES, CAPTURE):
        if (root / name).is_file():
            sources.append({"name": name, "sha256": sha256_file(root / name)})

    poses: dict[int, dict[str, Any]] = {}
    if (root / POSES).is_file():
        for number, record in read_jsonl(root / POSES):
            where = f"line {number}"
            image_id = image_ref(record.get("image"), by_name, coco.imgs, root / POSES, where)
            timestamp = record.get("timestamp")
            if timestamp is not None and (not isinstance(timestamp, int) or isinstance(timestamp, bool)):
                raise InputError(root / POSES, f"timestamp must be integer microseconds, got {timestamp!r}", where)
            pose = None
            if "translation" in record or "rotation" in record:
                pose = read_pose(record, root / POSES, where, "pose")
            poses[image_id] = {"timestamp": timestamp, "pose": pose}

    expressions = read_jsonl(root / EXPRESSIONS)
    if not expressions:
        raise InputError(root / EXPRESSIONS, "has no expressions")
    expr_path = root / EXPRESSIONS
    frames: dict[int, dict[str, Any]] = {}
    rows_by_split: dict[str, list[dict[str, Any]]] = {}
    summaries: dict[str, RobotSplitSummary] = {}
    seen_ids: dict[str, int] = {}
    for position, (number, record) in enumerate(expressions):
        where = f"line {number}"
        text = record.get("expression")
        if not isinstance(text, str) or not text.strip():
            raise InputError(expr_path, "record has no expression text", where)
        image_id = image_ref(record.get("image"), by_name, coco.imgs, expr_path, where)
        target = record.get("target_annotation_id")
        if not isinstance(target, int) or isinstance(target, bool):
            raise InputError(expr_path, f"target_annotation_id must be an integer, got {target!r}", where)
        if target not in coco.anns:
            raise InputError(expr_path, f"target_annotation_id {target} is not in {ANNOTATIONS}", where)
        if coco.anns[target]["image_id"] != image_id:
            other = coco.imgs[coco.anns[target]["image_id"]]["file_name"]
            raise InputError(
                expr_path, f"annotation {target} is on image {other}, not on {record.get('image')!r}", where
            )
        sample_id = record.get("id", f"{capture_name}-{number:06d}")
        if not isinstance(sample_id, (str, int)) or isinstance(sample_id, bool):
            raise InputError(expr_path, f"id must be a string, got {sample_id!r}", where)
        sample_id = str(sample_id)
        if sample_id in seen_ids:
            raise InputError(expr_path, f"duplicate id {sample_id!r} (first on line {seen_ids[sample_id]})", where)
        seen_ids[sample_id] = number
        split = record.get("split", default_split)
        if not isinstance(split, str) or not split:
            raise InputError(expr_path, f"split must be a non-empty string, got {split!r}", where)
        tags = record.get("tags")
        if tags is not None and (not isinstance(tags, list) or not all(isinstance(t, str) for t in tags)):
            raise InputError(expr_path, "tags must be a list of strings", where)
        summary = summaries.setdefault(split, RobotSplitSummary(split=split, variant="robot capture"))
        if image_id not in frames:
            frames[image_id] = _frame(root, coco, image_id, categories, cameras, depth_scale, summary)
        frame = frames[image_id]
        candidates = [dict(c, is_target=c["id"] == str(target)) for c in frame["candidates"]]
        target_candidate = next(c for c in candidates if c["is_target"])
        pose = poses.get(image_id, {})
        summary.rows += 1
        summary.candidates += len(candidates)
        summary.rows_with_candidates += 1
        summary.images_found += 1
        rows_by_split.setdefault(split, []).append(
            {
                "sample_id": sample_id,
                "dataset": DATASET,
                "split": split,
                "expression": text.strip(),
                "frame_id": frame["file_name"],
                "scene_id": frame["scene"] or capture_name,
                "image_path": frame["image_path"],
                "image_width": frame["width"],
                "image_height": frame["height"],
                "target_box": list(target_candidate["box"]),
                "target_category": target_candidate["category"],
                "target_id": str(target),
                "target_box_3d": None
                if target_candidate["center_3d"] is None
                else {"center": target_candidate["center_3d"], "size": None, "rotation": None, "frame": "camera"},
                "camera_intrinsic": frame["intrinsic"],
                "camera_extrinsic": frame["extrinsic"],
                "ego_pose": pose.get("pose"),
                "timestamp": pose.get("timestamp", frame["timestamp"]),
                "depth_path": frame["depth_path"],
                "candidates": candidates,
                "expression_tags": tags,
            }
        )
        if on_progress is not None and (position % 200 == 0 or position == len(expressions) - 1):
            on_progress(DATASET, position + 1, len(expressions))

    tables = {}
    for split, rows in rows_by_split.items():
        table = rows_to_table(rows)
        validate_table(table, source=expr_path)
        options = {
            "image_root": str(Path(root).resolve()),
            "capture": capture_name,
            "depth_scale": depth_scale,
            "depth_rule": "median valid depth in box",
        }
        if capture.get("taxonomy"):
            options["taxonomy"] = capture["taxonomy"]
        meta = provenance(DATASET, split, sources, options)
        meta["category_groups"] = groups
        tables[split] = (table, meta)
    out_dir = Path(out) / DATASET
    paths = {split: write_table(table, out_dir / f"{split}.parquet", meta) for split, (table, meta) in tables.items()}
    return PrepareResult(paths=paths, summaries=dict(summaries))


def _category_groups(
    names: Iterable[str], given: Mapping[str, str] | None, capture: Mapping[str, Any], capture_path: Path
) -> dict[str, str]:
    """{COCO category name: group}: each category its own group unless the mapping names another."""
    where: Path | None = None if given is not None else capture_path
    mapping = check_category_groups(given if given is not None else capture.get("category_groups") or {}, where)
    names = list(names)
    unknown = sorted(set(mapping) - set(names))
    if unknown:
        raise InputError(
            where, f"category_groups names {', '.join(map(repr, unknown))}, not a category of {ANNOTATIONS}"
        )
    return {name: mapping.get(name, name) for name in names}


def _frame(
    root: Path,
    coco: Any,
    image_id: int,
    categories: Mapping[int, str],
    cameras: Mapping[str, Mapping[str, Any]],
    depth_scale: float,
    summary: RobotSplitSummary,
) -> dict[str, Any]:
    """One image's checked files, camera, depth and candidates."""
    image = coco.imgs[image_id]
    coco_path = root / ANNOTATIONS
    where = f"image {image['file_name']} (id {image_id})"
    relative = image["file_name"]
    if relative.startswith("images/") and not (root / "images" / relative).is_file():
        relative = relative[len("images/") :]  # Label Studio writes file_name as images/NAME
    file = root / "images" / relative
    if not file.is_file():
        raise InputError(file, f"image file not found (listed in {ANNOTATIONS} as id {image_id})")
    actual = image_size(file)
    if actual != (image["width"], image["height"]):
        raise InputError(
            file, f"image is {actual[0]}x{actual[1]}, {ANNOTATIONS} says {image['width']}x{image['height']}"
        )
    camera = None
    if cameras:
        name = image.get("camera")
        if name is None:
            if len(cameras) > 1:
                raise InputError(coco_path, f"image has no 'camera' field and {CAMERAS} lists several cameras", where)
            name = next(iter(cameras))
        if name not in cameras:
            raise InputError(coco_path, f"camera {name!r} is not in {CAMERAS}", where)
        camera = cameras[name]
    depth_name = image.get("depth_file") or str(Path(relative).with_suffix(".png"))
    depth_file = root / "depth" / depth_name
    depth = None
    if image.get("depth_file") and not depth_file.is_file():
        raise InputError(depth_file, f"depth file not found (named by {where} in {ANNOTATIONS})")
    if depth_file.is_file():
        depth = read_depth(depth_file, image["width"], image["height"], depth_scale)
    timestamp = image.get("timestamp")
    if timestamp is not None and (not isinstance(timestamp, int) or isinstance(timestamp, bool)):
        raise InputError(coco_path, f"timestamp must be integer microseconds, got {timestamp!r}", where)
    candidates = []
    for annotation in coco.loadAnns(coco.getAnnIds(imgIds=[image_id])):
        x, y, w, h = (float(v) for v in annotation["bbox"])
        x1, y1 = max(x, 0.0), max(y, 0.0)  # within BOX_TOLERANCE of the border: clip
        x2, y2 = min(x + w, float(image["width"])), min(y + h, float(image["height"]))
        if x2 <= x1 or y2 <= y1:
            raise InputError(coco_path, f"bbox of annotation {annotation['id']} has no area inside the image", where)
        box = [x1, y1, x2 - x1, y2 - y1] if (x1, y1, x2, y2) != (x, y, x + w, y + h) else [x, y, w, h]
        center = None
        if depth is not None and camera is not None:
            point = depth_center(depth, box, camera["intrinsic"])
            if point is None:
                summary.without_depth_reading += 1
            else:
                center = point.tolist()
                summary.with_depth += 1
        score = annotation.get("score")
        candidates.append(
            {
                "id": str(annotation["id"]),
                "category": categories[annotation["category_id"]],
                "box": box,
                "score": float(score) if isinstance(score, (int, float)) and not isinstance(score, bool) else None,
                "source": "gt",
                "center_3d": center,
                "distance": None if center is None else float(np.linalg.norm(center)),
            }
        )
    return {
        "file_name": image["file_name"],
        "image_path": f"images/{relative}",
        "width": image["width"],
        "height": image["height"],
        "scene": image.get("sequence") if isinstance(image.get("sequence"), str) else None,
        "intrinsic": None if camera is None else camera["intrinsic"],
        "extrinsic": None if camera is None else camera["extrinsic"],
        "depth_path": f"depth/{depth_name}" if depth is not None else None,
        "timestamp": timestamp,
        "candidates": candidates,
    }
