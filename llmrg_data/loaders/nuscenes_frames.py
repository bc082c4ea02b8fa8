"""One nuScenes camera frame: its calibration, pose and ground-truth objects, and its LiDAR points.

    tables = NuScenesTables.read(root, version, [camera_token], lidar=True)
    frame = camera_frame(tables, camera_token)       # objects in the camera frame, their 2D boxes
    points_cam, uv = frame_lidar_points(tables, camera_token)   # the devkit's selected points
    centroids, counts = lidar_cues_for_boxes(tables, camera_token, boxes_xywh)   # any 2D boxes

The objects are the devkit's ``get_boxes`` (interpolated for non-key frames) moved into the
camera frame as ``get_sample_data`` does, with the 2D box of the export script's rule
(:func:`llmrg_data.geometry.project_boxes_2d`). Rotations are given with ``w >= 0``.

The LiDAR points are those ``map_pointcloud_to_image`` keeps: the sample's key-frame LIDAR_TOP
sweep mapped lidar -> ego (sweep time) -> global -> ego (image time) -> camera with one float64
4x4 matrix, deeper than 1 m, with pixels strictly inside the image less a 1 px margin
(``1 < u < W - 1``, ``1 < v < H - 1``), in the sweep's order.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from llmrg_data import geometry, quaternions
from llmrg_data.errors import InputError
from llmrg_data.loaders.nuscenes_tables import NuScenesTables

MIN_LIDAR_DEPTH = 1.0  # metres, as the devkit's map_pointcloud_to_image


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
    is_key_frame: bool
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

    @cached_property
    def columns(self) -> tuple[list[Any], list[Any], list[Any], list[Any], list[float]]:
        """Boxes, centres, sizes, rotations (a tuple of floats each) and distances, made once for all
        the frame's rows. Tuples, not lists: the garbage collector stops tracking a tuple of floats
        after its first pass, where the ~1.5 M lists of a full nuScenes prepare made every later
        pass walk them all (2 s of 20; measured in benchmarks/nuscenes_tables.py)."""
        distances = np.linalg.norm(self.centers, axis=1).tolist() if len(self.centers) else []
        arrays = (self.boxes, self.centers, self.sizes, self.rotations)
        boxes, centers, sizes, rotations = (list(map(tuple, array.tolist())) for array in arrays)
        return boxes, centers, sizes, rotations, distances


def _pose(tables: NuScenesTables, table: str, record: dict[str, Any]) -> tuple[list[float], list[float]]:
    return tables.vector(record, "translation", 3, table), tables.vector(record, "rotation", 4, table)


def camera_frame(tables: NuScenesTables, camera_token: str) -> Frame:
    """The camera image ``camera_token`` with its ground-truth objects moved into the camera frame."""
    sd = tables.get("sample_data", camera_token)
    calibration = tables.get("calibrated_sensor", sd["calibrated_sensor_token"])
    ego = tables.get("ego_pose", sd["ego_pose_token"])
    intrinsic = np.asarray(calibration.get("camera_intrinsic") or [], dtype=np.float64)
    if intrinsic.shape != (3, 3) or not np.all(np.isfinite(intrinsic)):
        raise InputError(tables.path("calibrated_sensor"), "camera_intrinsic is not 3x3", calibration["token"])
    width, height = sd.get("width"), sd.get("height")
    if not isinstance(width, int) or not isinstance(height, int) or width <= 0 or height <= 0:
        raise InputError(tables.path("sample_data"), "camera record has no positive width/height", camera_token)
    cs_t, cs_r = _pose(tables, "calibrated_sensor", calibration)
    ego_t, ego_r = _pose(tables, "ego_pose", ego)
    global_to_camera = geometry.pose_matrix(cs_t, cs_r, inverse=True) @ geometry.pose_matrix(ego_t, ego_r, inverse=True)
    rotation_to_camera = quaternions.quaternion_multiply(
        quaternions.quaternion_conjugate(cs_r), quaternions.quaternion_conjugate(ego_r)
    )
    boxes = tables.boxes(camera_token)
    if boxes.tokens:
        centers, rotations = geometry.transform_boxes(
            global_to_camera, rotation_to_camera, boxes.centers, boxes.rotations
        )
        corners = geometry.box_corners(centers, boxes.sizes, rotations)
        boxes_2d = geometry.project_boxes_2d(corners, intrinsic, width, height)
    else:
        centers, rotations, boxes_2d = np.zeros((0, 3)), np.zeros((0, 4)), np.zeros((0, 4))
    sample = tables.get("sample", sd["sample_token"])
    return Frame(
        token=camera_token,
        sample_token=sd["sample_token"],
        scene_token=sample.get("scene_token") or "",
        filename=sd.get("filename") or "",
        width=width,
        height=height,
        timestamp=int(sd["timestamp"]),
        is_key_frame=bool(sd.get("is_key_frame")),
        intrinsic=intrinsic,
        calibration={"translation": cs_t, "rotation": cs_r},
        ego_pose={"translation": ego_t, "rotation": ego_r},
        annotation_tokens=boxes.tokens,
        categories=boxes.categories,
        visibility=boxes.visibility,
        centers=centers,
        sizes=boxes.sizes,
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


def lidar_to_camera_matrix(tables: NuScenesTables, lidar_token: str, camera_token: str) -> npt.NDArray[np.float64]:
    """4x4 float64: lidar -> ego (sweep time) -> global -> ego (image time) -> camera."""
    lidar = tables.get("sample_data", lidar_token)
    camera = tables.get("sample_data", camera_token)
    chain = []
    for table, token, inverse in (
        ("calibrated_sensor", lidar["calibrated_sensor_token"], False),
        ("ego_pose", lidar["ego_pose_token"], False),
        ("ego_pose", camera["ego_pose_token"], True),
        ("calibrated_sensor", camera["calibrated_sensor_token"], True),
    ):
        translation, rotation = _pose(tables, table, tables.get(table, token))
        chain.append(geometry.pose_matrix(translation, rotation, inverse=inverse))
    lidar_cs, lidar_ego, camera_ego_inv, camera_cs_inv = chain
    return camera_cs_inv @ camera_ego_inv @ lidar_ego @ lidar_cs


def lidar_token_of(tables: NuScenesTables, camera_token: str) -> str:
    """The key-frame LIDAR_TOP sample_data token of the camera image's sample."""
    token = tables.lidar_token(camera_token)
    if token is None:
        sample = tables.get("sample_data", camera_token)["sample_token"]
        raise InputError(tables.path("sample_data"), f"sample {sample} has no LIDAR_TOP key frame")
    return token


def frame_lidar_points(
    tables: NuScenesTables, camera_token: str, min_depth: float = MIN_LIDAR_DEPTH
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The points ``map_pointcloud_to_image`` keeps, in the camera frame (N, 3), and their pixels (N, 2)."""
    lidar_token = lidar_token_of(tables, camera_token)
    points = read_point_cloud(tables.dataroot / tables.get("sample_data", lidar_token)["filename"])
    camera = tables.get("sample_data", camera_token)
    intrinsic = np.asarray(tables.get("calibrated_sensor", camera["calibrated_sensor_token"])["camera_intrinsic"])
    points_cam = geometry.transform_points(lidar_to_camera_matrix(tables, lidar_token, camera_token), points)
    uv = geometry.project_to_image(points_cam, intrinsic)
    keep = (points_cam[:, 2] > min_depth) & geometry.in_image_mask(
        uv, camera["width"], camera["height"], margin=geometry.IMAGE_MARGIN
    )
    return points_cam[keep], uv[keep]


def lidar_cues_for_boxes(
    tables: NuScenesTables, camera_token: str, boxes: npt.ArrayLike, min_depth: float = MIN_LIDAR_DEPTH
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """LiDAR centroid (M, 3; NaN where no point) and point count (M,) for any xywh boxes on that image."""
    points_cam, uv = frame_lidar_points(tables, camera_token, min_depth)
    return geometry.lidar_cues(points_cam, uv, np.asarray(boxes, dtype=np.float64).reshape(-1, 4), min_depth)


def lidar_source(tables: NuScenesTables, camera_token: str) -> dict[str, Any]:
    """A row's ``lidar_path`` (the LIDAR_TOP sweep, relative to the root) and ``lidar_to_camera``
    (the 4x4 matrix of :func:`lidar_to_camera_matrix`), so a method can compute the cue of its own boxes."""
    lidar_token = lidar_token_of(tables, camera_token)
    return {
        "lidar_path": tables.get("sample_data", lidar_token)["filename"],
        "lidar_to_camera": lidar_to_camera_matrix(tables, lidar_token, camera_token).tolist(),
    }
