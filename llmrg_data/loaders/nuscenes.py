"""Talk2Car on the full nuScenes -> the shared schema, with ground-truth candidates and LiDAR cues.

    result = prepare_nuscenes(nusc_root, out, commands=commands_dir)            # GT candidates
    result = prepare_nuscenes(nusc_root, out, commands=commands_dir, lidar=True)  # + LiDAR cues
    result.paths["val"]                        # OUT/talk2car-nuscenes/val.parquet

    nusc = load_nuscenes(nusc_root, "v1.0-trainval")   # the devkit's NuScenes, with checked tables
    centroids, counts = lidar_cues_for_boxes(nusc, camera_token, boxes_xywh)   # any 2D boxes

Each Talk2Car command's ``sample_token`` is a CAM_FRONT *sample_data* token. Its row gets the
real image path (``samples/CAM_FRONT/...jpg``), the camera intrinsic, the calibrated sensor
(``camera_extrinsic``, sensor -> ego) and the ego pose (ego -> global) at the image time.

Candidates are the annotated objects of the frame's sample (interpolated by the devkit for
non-key frames) that are visible in the image, as ground truth (``source="gt"``, id = the
``sample_annotation`` token): category, 2D box, centre/size/rotation in the camera frame,
distance and nuScenes visibility level; ``is_target`` marks the command's ``box_token``. The
2D-box rule is the devkit's ``export_2d_annotations_as_json`` rule (see
:mod:`llmrg_data.geometry`): convex hull of the projected corners in front of the camera,
intersected with the image. The referred object's projection is compared with the command's
``2d_box`` (IoU); disagreements are counted and reported. ``target_box`` stays the command's
``2d_box`` (the benchmark's ground truth), or the projection where the command has none.

With ``lidar=True`` the sample's LIDAR_TOP sweep is mapped into the camera (lidar -> ego ->
global -> ego at the camera time -> camera, one 4x4 matrix, float64), and for every candidate
box the points inside it deeper than 1 m give ``lidar_centroid`` (median x, y, z) and
``lidar_points`` (count): one projection per frame, one mask for all its boxes. Each row then
also carries ``lidar_path`` (the sweep, relative to the root like ``image_path``) and
``lidar_to_camera`` (that 4x4 matrix), so a method can compute the same cue for its own boxes.

With ``proposals`` (the C4AV CenterNet file) the candidates are the proposals instead
(``source="proposal"``), with their LiDAR cues when ``lidar=True``.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from llmrg_data import geometry
from llmrg_data.boxes import iou_xywh
from llmrg_data.errors import InputError
from llmrg_data.fileio import sha256_file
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

if TYPE_CHECKING:
    from nuscenes.nuscenes import NuScenes

DATASET = "talk2car-nuscenes"
TABLES = (
    "category",
    "attribute",
    "visibility",
    "instance",
    "sensor",
    "calibrated_sensor",
    "ego_pose",
    "log",
    "scene",
    "sample",
    "sample_data",
    "sample_annotation",
    "map",
)
MIN_LIDAR_DEPTH = 1.0  # metres, as the devkit's map_pointcloud_to_image
AGREEMENT_IOU = 0.5  # projection vs the command's 2d_box below this is reported
BOX_RULE = "devkit export_2d_annotations_as_json: hull of projected corners with z > 0, intersected with the image"
INSTALL_HINT = "pip install 'llmrg-data[nuscenes]'"

ProgressCallback = Callable[[str, int, int], None]


@dataclass
class NuScenesSplitSummary(SplitSummary):
    """The Talk2Car counts plus the nuScenes checks: 2d_box agreement and LiDAR coverage."""

    disagreements: int = 0
    disagreement_examples: list[str] = field(default_factory=list)
    target_not_visible: int = 0
    projected_targets: int = 0
    lidar_points: int = 0
    boxes_without_points: int = 0


@dataclass
class Frame:
    """One camera image with its calibration, pose and ground-truth objects in the camera frame."""

    token: str
    sample_token: str
    scene_token: str
    filename: str
    width: int
    height: int
    timestamp: int
    intrinsic: npt.NDArray[np.float64]
    calibration: dict[str, Any]
    ego_pose: dict[str, Any]
    annotation_tokens: list[str]
    categories: list[str]
    visibility: list[str | None]
    centers: npt.NDArray[np.float64]
    sizes: npt.NDArray[np.float64]
    rotations: npt.NDArray[np.float64]
    boxes: npt.NDArray[np.float64]  # (M, 4) xywh, NaN where not visible


def _devkit() -> Any:
    """The ``nuscenes`` package, or an InputError naming the extra to install."""
    try:
        import nuscenes.nuscenes as devkit
    except ImportError:
        raise InputError(None, f"nuscenes-devkit is not installed: {INSTALL_HINT}") from None
    return devkit


def check_tables(root: str | Path, version: str) -> Path:
    """The tables folder ``ROOT/VERSION``; InputError when it or any of the 13 tables is missing."""
    root = Path(root)
    if not root.is_dir():
        raise InputError(root, "nuScenes root not found" if not root.exists() else "is not a folder")
    tables_dir = root / version
    if not tables_dir.is_dir():
        present = sorted(p.name for p in root.iterdir() if p.is_dir() and p.name.startswith("v1.0"))
        hint = f" (found {', '.join(present)})" if present else ""
        raise InputError(tables_dir, f"tables folder for version {version!r} not found{hint}")
    missing = [f"{name}.json" for name in TABLES if not (tables_dir / f"{name}.json").is_file()]
    if missing:
        raise InputError(tables_dir, f"missing nuScenes tables: {', '.join(missing)}")
    return tables_dir


def load_nuscenes(root: str | Path, version: str) -> NuScenes:
    """The devkit's ``NuScenes`` for ``root``/``version``, with every table problem as one InputError."""
    devkit = _devkit()
    tables_dir = check_tables(root, version)

    class CheckedNuScenes(devkit.NuScenes):  # type: ignore[misc, name-defined]
        def __load_table__(self, table_name: str) -> Any:  # noqa: N802 - the devkit's hook
            path = tables_dir / f"{table_name}.json"
            try:
                records = json.loads(path.read_bytes())
            except (OSError, ValueError) as error:
                raise InputError(path, f"not a readable JSON table ({error.__class__.__name__})") from None
            if not isinstance(records, list):
                raise InputError(path, f"expected a list of records, got {type(records).__name__}")
            for index, record in enumerate(records):
                if not isinstance(record, dict) or not isinstance(record.get("token"), str):
                    raise InputError(path, "record has no token", f"record {index}")
            if table_name == "map":
                if not records:
                    raise InputError(path, "is empty; the devkit needs a map record whose log_tokens cover every log")
                for index, record in enumerate(records):
                    file = Path(self.dataroot) / str(record.get("filename", ""))
                    if not record.get("filename") or not file.is_file():
                        raise InputError(path, f"map file {record.get('filename')!r} not found", f"record {index}")
                    if not isinstance(record.get("log_tokens"), list):
                        raise InputError(path, "record has no log_tokens list", f"record {index}")
                covered = {token for record in records for token in record["log_tokens"]}
                for log in getattr(self, "log", []):
                    if log["token"] not in covered:
                        raise InputError(path, f"no map record covers log {log['token']}")
            return records

    try:
        return CheckedNuScenes(version=version, dataroot=str(root), verbose=False)
    except InputError:
        raise
    except (KeyError, IndexError, TypeError, AssertionError) as error:
        raise InputError(tables_dir, f"inconsistent nuScenes tables ({error.__class__.__name__}: {error})") from None


def _pose(record: Mapping[str, Any], path: Path, what: str) -> tuple[list[float], list[float]]:
    where = f"{what} {record.get('token')}"
    values = []
    for name, length in (("translation", 3), ("rotation", 4)):
        value = _float_list(record.get(name), path, where, name, length)
        if value is None:
            raise InputError(path, f"record has no {name}", where)
        values.append(value)
    return values[0], values[1]


def camera_frame(nusc: NuScenes, camera_token: str) -> Frame:
    """The camera image ``camera_token`` with its ground-truth objects moved into the camera frame."""
    tables_dir = Path(nusc.dataroot) / nusc.version
    sd = nusc.get("sample_data", camera_token)
    calibration = nusc.get("calibrated_sensor", sd["calibrated_sensor_token"])
    ego = nusc.get("ego_pose", sd["ego_pose_token"])
    intrinsic = np.asarray(calibration.get("camera_intrinsic") or [], dtype=np.float64)
    if intrinsic.shape != (3, 3):
        raise InputError(tables_dir / "calibrated_sensor.json", "camera_intrinsic is not 3x3", calibration["token"])
    cs_t, cs_r = _pose(calibration, tables_dir / "calibrated_sensor.json", "calibrated_sensor")
    ego_t, ego_r = _pose(ego, tables_dir / "ego_pose.json", "ego_pose")
    global_to_camera = geometry.pose_matrix(cs_t, cs_r, inverse=True) @ geometry.pose_matrix(ego_t, ego_r, inverse=True)
    rotation_to_camera = geometry.quaternion_multiply(
        geometry.quaternion_conjugate(cs_r), geometry.quaternion_conjugate(ego_r)
    )
    boxes = nusc.get_boxes(camera_token)
    tokens = [box.token for box in boxes]
    if boxes:
        centers = np.array([box.center for box in boxes], dtype=np.float64)
        sizes = np.array([box.wlh for box in boxes], dtype=np.float64)
        rotations = np.array([box.orientation.elements for box in boxes], dtype=np.float64)
        centers, rotations = geometry.transform_boxes(global_to_camera, rotation_to_camera, centers, rotations)
        corners = geometry.box_corners(centers, sizes, rotations)
        width, height = int(sd["width"]), int(sd["height"])
        boxes_2d = geometry.project_boxes_2d(corners, intrinsic, width, height)
    else:
        centers = sizes = np.zeros((0, 3))
        rotations = np.zeros((0, 4))
        boxes_2d = np.zeros((0, 4))
    visibility = []
    for token in tokens:
        visibility_token = nusc.get("sample_annotation", token).get("visibility_token")
        level = None
        if visibility_token:
            level = nusc.get("visibility", visibility_token).get("level")
        visibility.append(level)
    sample = nusc.get("sample", sd["sample_token"])
    return Frame(
        token=camera_token,
        sample_token=sd["sample_token"],
        scene_token=sample["scene_token"],
        filename=sd["filename"],
        width=int(sd["width"]),
        height=int(sd["height"]),
        timestamp=int(sd["timestamp"]),
        intrinsic=intrinsic,
        calibration={"translation": cs_t, "rotation": cs_r},
        ego_pose={"translation": ego_t, "rotation": ego_r},
        annotation_tokens=tokens,
        categories=[box.name for box in boxes],
        visibility=visibility,
        centers=centers,
        sizes=sizes,
        rotations=rotations,
        boxes=boxes_2d,
    )


def read_point_cloud(path: str | Path) -> npt.NDArray[np.float64]:
    """The x, y, z columns (N, 3) of a nuScenes LiDAR ``.pcd.bin`` (float32 rows x, y, z, intensity, ring)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "point cloud not found" if not path.exists() else "is not a file")
    try:
        raw = np.fromfile(path, dtype=np.float32)
    except (OSError, ValueError) as error:
        raise InputError(path, f"cannot read point cloud ({error.__class__.__name__})") from None
    if raw.size == 0 or raw.size % 5:
        raise InputError(
            path, f"not a nuScenes LiDAR point cloud: {path.stat().st_size} bytes is not a whole number of 5-float rows"
        )
    points = raw.reshape(-1, 5)[:, :3].astype(np.float64)
    if not np.all(np.isfinite(points)):
        raise InputError(path, "point cloud has non-finite coordinates")
    return points


def lidar_to_camera_matrix(nusc: NuScenes, lidar_token: str, camera_token: str) -> npt.NDArray[np.float64]:
    """4x4 float64: lidar -> ego (sweep time) -> global -> ego (image time) -> camera."""
    tables_dir = Path(nusc.dataroot) / nusc.version
    lidar = nusc.get("sample_data", lidar_token)
    camera = nusc.get("sample_data", camera_token)
    chain = []
    for record, table, inverse in (
        (nusc.get("calibrated_sensor", lidar["calibrated_sensor_token"]), "calibrated_sensor", False),
        (nusc.get("ego_pose", lidar["ego_pose_token"]), "ego_pose", False),
        (nusc.get("ego_pose", camera["ego_pose_token"]), "ego_pose", True),
        (nusc.get("calibrated_sensor", camera["calibrated_sensor_token"]), "calibrated_sensor", True),
    ):
        translation, rotation = _pose(record, tables_dir / f"{table}.json", table)
        chain.append(geometry.pose_matrix(translation, rotation, inverse=inverse))
    lidar_cs, lidar_ego, camera_ego_inv, camera_cs_inv = chain
    return camera_cs_inv @ camera_ego_inv @ lidar_ego @ lidar_cs


def lidar_token_of(nusc: NuScenes, camera_token: str, channel: str = "LIDAR_TOP") -> str:
    """The LiDAR sample_data token of the camera image's sample."""
    sd = nusc.get("sample_data", camera_token)
    sample = nusc.get("sample", sd["sample_token"])
    token = sample["data"].get(channel)
    if token is None:
        tables = Path(nusc.dataroot) / nusc.version / "sample_data.json"
        raise InputError(tables, f"sample {sd['sample_token']} has no {channel} sweep")
    return token


def frame_lidar_points(
    nusc: NuScenes, camera_token: str, channel: str = "LIDAR_TOP"
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The sample's sweep in the camera frame (N, 3) and its pixels (N, 2); float64 throughout."""
    lidar_token = lidar_token_of(nusc, camera_token, channel)
    record = nusc.get("sample_data", lidar_token)
    points = read_point_cloud(Path(nusc.dataroot) / record["filename"])
    camera = nusc.get("sample_data", camera_token)
    intrinsic = np.asarray(nusc.get("calibrated_sensor", camera["calibrated_sensor_token"])["camera_intrinsic"])
    points_cam = geometry.transform_points(lidar_to_camera_matrix(nusc, lidar_token, camera_token), points)
    return points_cam, geometry.project_to_image(points_cam, intrinsic)


def lidar_cues_for_boxes(
    nusc: NuScenes, camera_token: str, boxes: npt.ArrayLike, min_depth: float = MIN_LIDAR_DEPTH
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """LiDAR centroid (M, 3; NaN where no point) and point count (M,) for any xywh boxes on that image."""
    points_cam, uv = frame_lidar_points(nusc, camera_token)
    return geometry.lidar_cues(points_cam, uv, np.asarray(boxes, dtype=np.float64).reshape(-1, 4), min_depth)


def _lidar_source(nusc: NuScenes, camera_token: str, seen: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The row's ``lidar_path`` and ``lidar_to_camera`` for the camera image (once per frame, kept in ``seen``)."""
    if camera_token not in seen:
        lidar_token = lidar_token_of(nusc, camera_token)
        seen[camera_token] = {
            "lidar_path": nusc.get("sample_data", lidar_token)["filename"],
            "lidar_to_camera": lidar_to_camera_matrix(nusc, lidar_token, camera_token).tolist(),
        }
    return seen[camera_token]


def _gt_candidates(frame: Frame, target_token: str | None, fallback_box: list[float] | None) -> list[dict[str, Any]]:
    candidates = []
    for index, token in enumerate(frame.annotation_tokens):
        box = frame.boxes[index]
        is_target = token == target_token
        if np.isnan(box[0]):
            if not (is_target and fallback_box is not None):
                continue
            box_list = list(fallback_box)
        else:
            box_list = [float(v) for v in box]
        center = frame.centers[index]
        candidates.append(
            {
                "id": token,
                "category": frame.categories[index],
                "box": box_list,
                "score": None,
                "source": "gt",
                "center_3d": center.tolist(),
                "size_3d": frame.sizes[index].tolist(),
                "rotation_3d": frame.rotations[index].tolist(),
                "distance": float(np.linalg.norm(center)),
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
    commands_dir = _resolve_commands_dir(Path(commands))
    chosen = resolve_splits(commands_dir, splits)
    command_sets = {split: read_commands(commands_dir / f"{split}_commands.json") for split in chosen}
    proposals_path = Path(proposals) if proposals is not None else None
    proposal_table = read_proposals(proposals_path) if proposals_path is not None else None
    nusc = load_nuscenes(root, version)
    tables_dir = root / version
    table_sources = [{"name": f"{version}/{n}.json", "sha256": sha256_file(tables_dir / f"{n}.json")} for n in TABLES]

    frames: dict[str, Frame] = {}
    lidar_cache: dict[str, tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]] = {}
    lidar_sources: dict[str, dict[str, Any]] = {}
    tables = {}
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
                try:
                    sd = nusc.get("sample_data", frame_token)
                except KeyError:
                    raise InputError(
                        commands_path, f"sample_token {frame_token} is not a sample_data token of {version}", where
                    ) from None
                if sd.get("sensor_modality") != "camera":
                    raise InputError(
                        commands_path,
                        f"sample_token {frame_token} is a {sd.get('channel')} record, expected a camera image",
                        where,
                    )
                frames[frame_token] = camera_frame(nusc, frame_token)
                frame = frames[frame_token]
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
                target_box_3d = {"center": translation, "size": size, "rotation": rotation, "frame": "camera"}
            if target_box is None:
                summary.null_targets += 1

            if split_proposals is not None:
                candidates = [dict(c) for c in split_proposals.get(token, [])]
            else:
                candidates = _gt_candidates(frame, box_token, target_box)
            if lidar and candidates:
                if frame_token not in lidar_cache:
                    lidar_cache[frame_token] = frame_lidar_points(nusc, frame_token)
                points_cam, uv = lidar_cache[frame_token]
                centroids, counts = geometry.lidar_cues(
                    points_cam, uv, np.array([c["box"] for c in candidates]), MIN_LIDAR_DEPTH
                )
                for candidate, centroid, count in zip(candidates, centroids, counts):
                    candidate["lidar_points"] = int(count)
                    candidate["lidar_centroid"] = None if count == 0 else centroid.tolist()
                    summary.lidar_points += int(count)
                    summary.boxes_without_points += int(count == 0)
            lidar_source = _lidar_source(nusc, frame_token, lidar_sources) if lidar else {}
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
                    **lidar_source,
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
        }
        tables[split] = (table, provenance(DATASET, split, sources, options))
        summaries[split] = summary

    out_dir = Path(out) / DATASET
    paths = {split: write_table(table, out_dir / f"{split}.parquet", meta) for split, (table, meta) in tables.items()}
    return PrepareResult(paths=paths, summaries=summaries)
