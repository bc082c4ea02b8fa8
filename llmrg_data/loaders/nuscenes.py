"""Talk2Car on the full nuScenes -> the shared schema, with ground-truth candidates and LiDAR cues.

    result = prepare_nuscenes(nusc_root, out, commands=commands_dir)            # GT candidates
    result = prepare_nuscenes(nusc_root, out, commands=commands_dir, lidar=True)  # + LiDAR cues
    result.paths["val"]                        # OUT/talk2car-nuscenes/val.parquet

The tables are read by the project itself (:mod:`llmrg_data.loaders.nuscenes_tables`: only the
records the commands' frames need); the geometry is :mod:`llmrg_data.loaders.nuscenes_frames`.
The tests check both against nuscenes-devkit 1.2.0, run in its own environment (docs/nuscenes.md).

Each Talk2Car command's ``sample_token`` is a CAM_FRONT *sample_data* token. Its row gets the
real image path (``samples/CAM_FRONT/...jpg``), the camera intrinsic, the calibrated sensor
(``camera_extrinsic``, sensor -> ego) and the ego pose (ego -> global) at the image time.

Candidates are the annotated objects of the frame's sample (interpolated as the devkit's
``get_boxes`` does for non-key frames) whose 2D box is non-empty, as ground truth
(``source="gt"``, id = the ``sample_annotation`` token): category, 2D box, centre/size/rotation
in the camera frame (rotation with ``w >= 0``), distance and nuScenes visibility level;
``is_target`` marks the command's ``box_token``. The 2D-box rule is the devkit's
``export_2d_annotations_as_json`` rule (see :mod:`llmrg_data.geometry`). The referred object's
projection is compared with the command's ``2d_box`` (IoU); disagreements are counted and
reported. ``target_box`` stays the command's ``2d_box``, or the projection where it has none.

With ``lidar=True`` the LiDAR points that the devkit's ``map_pointcloud_to_image`` keeps give
every candidate box its ``lidar_centroid`` (median x, y, z) and ``lidar_points`` (count). Each row
then also carries ``lidar_path`` (the sweep, relative to the root like ``image_path``) and
``lidar_to_camera`` (the 4x4 lidar -> camera matrix), so a method can compute the same cue for its
own boxes (:func:`llmrg_data.geometry.lidar_cues_for_boxes`).
With ``proposals`` (the C4AV CenterNet file) the candidates are the proposals instead.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from llmrg_data import geometry, quaternions
from llmrg_data.boxes import iou_xywh
from llmrg_data.errors import InputError
from llmrg_data.fileio import sha256_file
from llmrg_data.loaders.nuscenes_frames import (
    MIN_LIDAR_DEPTH,
    Frame,
    camera_frame,
    frame_lidar_points,
    lidar_cues_for_boxes,
    lidar_source,
    lidar_to_camera_matrix,
    lidar_token_of,
    read_point_cloud,
)
from llmrg_data.loaders.nuscenes_tables import TABLES, NuScenesTables, check_tables
from llmrg_data.loaders.talk2car import (
    PrepareResult,
    SplitSummary,
    _check_box,
    _float_list,
    find_commands_dir,
    read_commands,
    read_proposals,
    resolve_splits,
)
from llmrg_data.schema import provenance, rows_to_table, validate_table, write_table

__all__ = [
    "Frame",
    "NuScenesTables",
    "camera_frame",
    "check_tables",
    "frame_lidar_points",
    "lidar_cues_for_boxes",
    "lidar_to_camera_matrix",
    "lidar_token_of",
    "prepare_nuscenes",
    "read_point_cloud",
]

DATASET = "talk2car-nuscenes"
AGREEMENT_IOU = 0.5  # projection vs the command's 2d_box below this is reported
BOX_RULE = "devkit export_2d_annotations_as_json: hull of projected corners with z > 0, intersected with the image"
LIDAR_RULE = "devkit map_pointcloud_to_image: depth > 1 m, 1 < u < W - 1, 1 < v < H - 1"
ROTATION_SIGN = "w >= 0"

ProgressCallback = Callable[[str, int, int], None]


@dataclass
class NuScenesSplitSummary(SplitSummary):
    """The Talk2Car counts plus the nuScenes checks: 2d_box agreement and LiDAR coverage."""

    disagreements: int = 0
    disagreement_examples: list[str] = field(default_factory=list)
    target_not_visible: int = 0
    projected_targets: int = 0
    non_key_frames: int = 0
    lidar_points: int = 0
    boxes_without_points: int = 0


def _gt_candidates(frame: Frame, target_token: str | None, fallback_box: list[float] | None) -> list[dict[str, Any]]:
    """The frame's objects with a 2D box (and the target without one, on the command's box)."""
    boxes, centers, sizes, rotations, distances = frame.columns  # rotations w >= 0, as target_box_3d
    candidates = []
    for index, token in enumerate(frame.annotation_tokens):
        box = boxes[index]
        is_target = token == target_token
        if box[0] != box[0]:  # NaN: no 2D box
            if not (is_target and fallback_box is not None):
                continue
            box = list(fallback_box)
        candidates.append(
            {
                "id": token,
                "category": frame.categories[index],
                "box": box,
                "score": None,
                "source": "gt",
                "center_3d": centers[index],
                "size_3d": sizes[index],
                "rotation_3d": rotations[index],
                "distance": distances[index],
                "visibility": frame.visibility[index],
                "is_target": is_target if target_token is not None else None,
            }
        )
    return candidates


def _resolve_commands_dir(commands: Path) -> Path:
    if commands.is_dir() and any(commands.glob("*_commands.json")):
        return commands
    return find_commands_dir(commands)


def prepare_nuscenes(
    root: str | Path,
    out: str | Path,
    commands: str | Path,
    version: str = "v1.0-trainval",
    splits: Sequence[str] | None = None,
    lidar: bool = False,
    proposals: str | Path | None = None,
    on_progress: ProgressCallback | None = None,
) -> PrepareResult:
    """Prepare Talk2Car commands on nuScenes into ``OUT/talk2car-nuscenes/{split}.parquet``.

    Every split is read, checked and computed before any file is written (atomic writes).
    """
    root = Path(root)
    check_tables(root, version)
    commands_dir = _resolve_commands_dir(Path(commands))
    chosen = resolve_splits(commands_dir, splits)
    command_sets = {split: read_commands(commands_dir / f"{split}_commands.json") for split in chosen}
    proposals_path = Path(proposals) if proposals is not None else None
    proposal_table = read_proposals(proposals_path) if proposals_path is not None else None
    camera_tokens = {record["sample_token"] for records in command_sets.values() for record in records}

    def on_table(done: int, total: int) -> None:
        if on_progress is not None:
            on_progress("tables", done, total)

    tables = NuScenesTables.read(root, version, camera_tokens, lidar=lidar, on_table=on_table)
    table_sources = [{"name": f"{version}/{n}.json", "sha256": tables.sha256[n]} for n in TABLES]

    frames: dict[str, Frame] = {}
    lidar_cache: dict[str, tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]] = {}
    lidar_sources: dict[str, dict[str, Any]] = {}  # camera token -> the rows' lidar_path, lidar_to_camera
    prepared = {}
    summaries: dict[str, SplitSummary] = {}
    for split in chosen:
        commands_path = commands_dir / f"{split}_commands.json"
        split_proposals = proposal_table.get(split, {}) if proposal_table is not None else None
        summary = NuScenesSplitSummary(split=split, variant=f"nuScenes {version}" + (" + LiDAR" if lidar else ""))
        rows = []
        records = command_sets[split]
        for index, record in enumerate(records):
            token = record["command_token"]
            where = f"commands[{index}] (command_token {token})"
            frame_token = record["sample_token"]
            if frame_token not in frames:
                sd = tables.records["sample_data"].get(frame_token)
                if sd is None:
                    raise InputError(
                        commands_path, f"sample_token {frame_token} is not a sample_data token of {version}", where
                    )
                if sd.get("sensor_modality") != "camera":
                    raise InputError(
                        commands_path,
                        f"sample_token {frame_token} is a {sd.get('channel')} record, expected a camera image",
                        where,
                    )
                frames[frame_token] = camera_frame(tables, frame_token)
                frame = frames[frame_token]
                summary.non_key_frames += not frame.is_key_frame
                if (root / frame.filename).is_file():
                    summary.images_found += 1
                else:
                    summary.missing_images += 1
                    if len(summary.missing_image_examples) < 3:
                        summary.missing_image_examples.append(str(root / frame.filename))
            frame = frames[frame_token]
            box_token = record.get("box_token") or None
            command_box = record.get("2d_box")
            target_box = (
                None
                if command_box is None
                else _check_box(command_box, frame.width, frame.height, commands_path, where)
            )
            target_box_3d = None
            if box_token is not None:
                if box_token not in frame.annotation_tokens:
                    raise InputError(
                        commands_path,
                        f"box_token {box_token} is not an annotation of sample {frame.sample_token}",
                        where,
                    )
                position = frame.annotation_tokens.index(box_token)
                projected = frame.boxes[position]
                if np.isnan(projected[0]):
                    summary.target_not_visible += 1
                elif target_box is not None:
                    overlap = float(iou_xywh(projected, target_box)[0])
                    if overlap < AGREEMENT_IOU:
                        summary.disagreements += 1
                        if len(summary.disagreement_examples) < 3:
                            summary.disagreement_examples.append(f"{token} (IoU {overlap:.2f})")
                else:
                    target_box = [float(v) for v in projected]
                    summary.projected_targets += 1
                target_box_3d = {
                    "center": frame.centers[position].tolist(),
                    "size": frame.sizes[position].tolist(),
                    "rotation": frame.rotations[position].tolist(),
                    "frame": "camera",
                }
            translation = _float_list(record.get("translation"), commands_path, where, "translation", 3)
            size = _float_list(record.get("size"), commands_path, where, "size", 3)
            rotation = _float_list(record.get("rotation"), commands_path, where, "rotation", 4)
            if translation is not None and size is not None and rotation is not None:
                rotation = quaternions.positive_w(rotation).tolist()  # one sign convention with the candidates
                target_box_3d = {"center": translation, "size": size, "rotation": rotation, "frame": "camera"}
            if target_box is None:
                summary.null_targets += 1

            if split_proposals is not None:
                candidates = [dict(c) for c in split_proposals.get(token, [])]
            else:
                candidates = _gt_candidates(frame, box_token, target_box)
            if lidar and candidates:
                if frame_token not in lidar_cache:
                    lidar_cache[frame_token] = frame_lidar_points(tables, frame_token)
                points_cam, uv = lidar_cache[frame_token]
                centroids, counts = geometry.lidar_cues(
                    points_cam, uv, np.array([c["box"] for c in candidates]), MIN_LIDAR_DEPTH
                )
                for candidate, centroid, count in zip(candidates, centroids, counts):
                    candidate["lidar_points"] = int(count)
                    candidate["lidar_centroid"] = None if count == 0 else centroid.tolist()
                    summary.lidar_points += int(count)
                    summary.boxes_without_points += int(count == 0)
            if lidar and frame_token not in lidar_sources:
                lidar_sources[frame_token] = lidar_source(tables, frame_token)
            if candidates:
                summary.candidates += len(candidates)
                summary.rows_with_candidates += 1
            rows.append(
                {
                    "sample_id": token,
                    "dataset": DATASET,
                    "split": split,
                    "expression": record["command"],
                    "frame_id": frame_token,
                    "scene_id": record.get("scene_token") or frame.scene_token,
                    "image_path": frame.filename,
                    "image_width": frame.width,
                    "image_height": frame.height,
                    "target_box": target_box,
                    "target_category": record.get("obj_name")
                    or (frame.categories[frame.annotation_tokens.index(box_token)] if box_token else None),
                    "target_id": box_token,
                    "target_box_3d": target_box_3d,
                    "camera_intrinsic": frame.intrinsic.tolist(),
                    "camera_extrinsic": frame.calibration,
                    "ego_pose": frame.ego_pose,
                    "timestamp": frame.timestamp,
                    "candidates": candidates or None,
                    **lidar_sources.get(frame_token, {}),
                }
            )
            if on_progress is not None and (index % 200 == 0 or index == len(records) - 1):
                on_progress(split, index + 1, len(records))
        summary.rows = len(rows)
        table = rows_to_table(rows)
        validate_table(table, source=commands_path)
        sources = [{"name": commands_path.name, "sha256": sha256_file(commands_path)}, *table_sources]
        if proposals_path is not None:
            sources.append({"name": proposals_path.name, "sha256": sha256_file(proposals_path)})
        options = {
            "image_root": str(Path(root).resolve()),  # image_path is relative to it
            "version": version,
            "lidar": lidar,
            "proposals": proposals_path is not None,
            "box_rule": BOX_RULE,
            "min_lidar_depth": MIN_LIDAR_DEPTH,
            "lidar_rule": LIDAR_RULE,
            "rotation_sign": ROTATION_SIGN,
        }
        prepared[split] = (table, provenance(DATASET, split, sources, options))
        summaries[split] = summary

    out_dir = Path(out) / DATASET
    paths = {split: write_table(table, out_dir / f"{split}.parquet", meta) for split, (table, meta) in prepared.items()}
    return PrepareResult(paths=paths, summaries=summaries)
