"""A tiny but complete nuScenes dataroot, written from objects placed in the camera frame.

Used by the tests, the devkit oracle (tests/nuscenes_oracle/) and the LiDAR benchmark: all 13
tables (a non-empty ``map.json`` whose ``log_tokens`` cover the log, and its map PNG), one scene
with two samples, CAM_FRONT JPEGs and a LIDAR_TOP ``.pcd.bin`` (float32 rows ``x, y, z,
intensity, ring``), loadable with ``NuScenes(version=..., dataroot=...)``. The camera and LiDAR
have different ego poses (the sensors fire at different times), so the LiDAR -> camera chain is
exercised in full.

The first sample (``previous_sample_token``) holds the objects half a second earlier, moved and
turned (one with its quaternion stored negated, one turned by more than slerp's linear threshold;
``pedestrian`` is not in it). Between the two samples lie non-key CAM_FRONT frames
(``non_key_camera_tokens``: at 25 % and 70 % of the interval, and one stamped after the second
sample, which the devkit clamps), for which ``get_boxes`` interpolates. The sweep also holds
points whose pixels lie within 1 px of the image border, inside the boxes of ``border_car`` and
``crossing_truck`` (``margin_points``), which ``map_pointcloud_to_image`` drops.

    scene = write_synthetic_nuscenes(root, objects=default_objects())
    scene.camera_token, scene.lidar_token, scene.annotation_tokens["car_ahead"]
    scene.placed_points["car_ahead"]     # camera-frame points written inside that object

    python -m llmrg_data.loaders.nuscenes_synthetic ROOT    # writes the default scene under ROOT
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from llmrg_data.geometry import backproject, pose_matrix, transform_points
from llmrg_data.loaders.nuscenes_clutter import background_points as clutter_points
from llmrg_data.quaternions import matrix_to_quaternion, quaternion_multiply

VERSION = "v1.0-mini"
IMAGE_SIZE = (1600, 900)
INTRINSIC = [[1266.417, 0.0, 816.267], [0.0, 1266.417, 491.507], [0.0, 0.0, 1.0]]
# CAM_FRONT and LIDAR_TOP calibrations close to nuScenes' own (a small tilt makes them non-trivial).
CAMERA_CALIBRATION = ([1.70079, 0.0159, 1.51095], [0.4998, -0.5030, 0.4997, -0.4974])
LIDAR_CALIBRATION = ([0.985793, 0.0, 1.84019], [0.706749, -0.015300, 0.017201, -0.707062])
CAMERA_EGO_POSE = ([411.4199, 1181.1975, 0.0], [0.5721, -0.0014, 0.0114, -0.8201])
LIDAR_EGO_POSE = ([411.3039, 1180.8903, 0.0], [0.5720, -0.0016, 0.0116, -0.8202])
CAMERA_TIMESTAMP = 1532402927612460
LIDAR_TIMESTAMP = 1532402927647951
PREVIOUS_TIMESTAMP = CAMERA_TIMESTAMP - 500_000  # the first sample, half a second before
NON_KEY_FRACTIONS = (0.25, 0.7, 1.2)  # of the interval; 1.2 lies after the second sample (clamped)
# how each object moved from the first sample (global metres) and turned (radians about global z)
PREVIOUS_MOTION = {
    "car_ahead": ((-1.5, 0.4, 0.0), 0.05),
    "border_car": ((0.8, -0.6, 0.0), -0.04),
    "crossing_truck": ((-2.0, 0.0, 0.1), 0.5),  # more than slerp's linear threshold (dot < 0.9995)
    "behind_car": ((0.0, 1.0, 0.0), 0.0),
    "off_to_the_side": ((0.3, 0.3, 0.0), 0.02),
}
NEGATED_IN_PREVIOUS = "border_car"  # its first-sample quaternion is stored as -q (slerp flips it back)
# pixels within 1 px of the border (dropped by the devkit) and just inside it (kept), at 6 m depth
MARGIN_PIXELS = [(0.3, 634.0), (0.6, 640.0), (0.95, 650.0), (1.05, 660.0), (1200.0, 899.4), (1599.3, 700.0)]
MARGIN_PIXELS += [(1200.0, 898.5), (1598.5, 705.0)]

VISIBILITY = [("1", "v0-40"), ("2", "v40-60"), ("3", "v60-80"), ("4", "v80-100")]


@dataclass
class PlacedObject:
    """An annotated object given in the CAM_FRONT frame: centre (m), size ``w, l, h``, yaw about the camera y axis."""

    name: str
    category: str
    center: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0
    visibility: str = "4"
    lidar_points: int = 0  # points written inside the object (shrunk box), 0 for none


@dataclass
class SyntheticNuScenes:
    """What was written: the dataroot, the version and the tokens the tests look up."""

    root: Path
    version: str
    scene_token: str
    sample_token: str
    camera_token: str
    lidar_token: str
    previous_sample_token: str = ""
    previous_camera_token: str = ""
    non_key_camera_tokens: list[str] = field(default_factory=list)
    annotation_tokens: dict[str, str] = field(default_factory=dict)
    previous_annotation_tokens: dict[str, str] = field(default_factory=dict)
    placed_points: dict[str, npt.NDArray[np.float64]] = field(default_factory=dict)
    margin_points: npt.NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    lidar_file: Path | None = None


def default_objects() -> list[PlacedObject]:
    """The test scene: fully visible objects, one cut by the border, one crossing the image plane, hidden ones."""
    return [
        PlacedObject("car_ahead", "vehicle.car", (2.0, 0.9, 15.0), (1.9, 4.6, 1.6), 0.3, "4", 41),
        PlacedObject("pedestrian", "human.pedestrian.adult", (-3.0, 0.7, 10.0), (0.6, 0.7, 1.8), 0.0, "3", 15),
        # Cut off by the left image border (the image edge is at x = -5.17 m at z = 8 m).
        PlacedObject("border_car", "vehicle.car", (-5.6, 0.9, 8.0), (1.9, 4.5, 1.6), 0.1, "2", 9),
        # Beside the ego vehicle: its rear corners are behind the camera (z < 0), its front ones in front.
        PlacedObject("crossing_truck", "vehicle.truck", (1.6, 0.5, 0.5), (1.8, 5.0, 2.5), 0.0, "1", 0),
        PlacedObject("behind_car", "vehicle.car", (0.0, 0.9, -12.0), (1.9, 4.6, 1.6), 0.0, "4", 0),
        PlacedObject("off_to_the_side", "movable_object.barrier", (40.0, 0.5, 6.0), (2.0, 0.5, 1.0), 0.0, "4", 0),
    ]


def _token(*parts: object) -> str:
    return hashlib.md5("/".join(str(p) for p in parts).encode()).hexdigest()


def _camera_to_global() -> npt.NDArray[np.float64]:
    return pose_matrix(*CAMERA_EGO_POSE) @ pose_matrix(*CAMERA_CALIBRATION)


def _camera_to_lidar() -> npt.NDArray[np.float64]:
    lidar_to_global = pose_matrix(*LIDAR_EGO_POSE) @ pose_matrix(*LIDAR_CALIBRATION)
    return np.linalg.inv(lidar_to_global) @ _camera_to_global()


def _yaw_quaternion(yaw: float) -> npt.NDArray[np.float64]:
    """Orientation of a box in the camera frame: its length (box x) along the camera z axis, turned by ``yaw``.

    A box's local axes are x = length, y = width, z = height; in the camera frame z is forward
    and y down, so the box is first rotated so that x -> z, y -> -x, z -> -y (right-handed), then turned about -y.
    """
    base_matrix = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])  # columns: images of x, y, z
    turn = np.array([[np.cos(yaw), 0.0, np.sin(yaw)], [0.0, 1.0, 0.0], [-np.sin(yaw), 0.0, np.cos(yaw)]])
    return matrix_to_quaternion(turn @ base_matrix)


def _points_inside(obj: PlacedObject, rng: np.random.Generator) -> npt.NDArray[np.float64]:
    """``obj.lidar_points`` camera-frame points strictly inside the object (box shrunk to 70 %)."""
    w, length, h = obj.size
    local = rng.uniform(-0.35, 0.35, size=(obj.lidar_points, 3)) * np.array([length, w, h])
    rotation = pose_matrix(obj.center, _yaw_quaternion(obj.yaw))
    return transform_points(rotation, local)


def _sample_data(token: str, sample: str, pose: str, calib: str, stamp: int, file: str, key: bool) -> dict[str, object]:
    camera = file.endswith(".jpg")
    return {
        "token": token,
        "sample_token": sample,
        "ego_pose_token": pose,
        "calibrated_sensor_token": calib,
        "timestamp": stamp,
        "fileformat": "jpg" if camera else "pcd",
        "is_key_frame": key,
        "height": IMAGE_SIZE[1] if camera else 0,
        "width": IMAGE_SIZE[0] if camera else 0,
        "filename": file,
        "prev": "",
        "next": "",
    }


def _annotation(token: str, sample: str, instance: str, obj: PlacedObject, center: list[float], rotation: list[float]):
    return {
        "token": token,
        "sample_token": sample,
        "instance_token": instance,
        "visibility_token": obj.visibility,
        "attribute_tokens": [],
        "translation": center,
        "size": list(obj.size),
        "rotation": rotation,
        "prev": "",
        "next": "",
        "num_lidar_pts": obj.lidar_points,
        "num_radar_pts": 0,
    }


def write_synthetic_nuscenes(
    root: str | Path,
    objects: list[PlacedObject] | None = None,
    version: str = VERSION,
    background_points: int = 200,
    seed: int = 0,
    write_lidar: bool = True,
) -> SyntheticNuScenes:
    """Write the tables, the map, the images and the point cloud under ``root``; return the tokens."""
    from PIL import Image

    root = Path(root)
    objects = default_objects() if objects is None else objects
    rng = np.random.default_rng(seed)
    tables_dir = root / version
    tables_dir.mkdir(parents=True, exist_ok=True)

    log_token, scene_token, sample_token = _token("log"), _token("scene"), _token("sample")
    previous_sample = _token("sample", "previous")
    camera_sensor, lidar_sensor = _token("sensor", "CAM_FRONT"), _token("sensor", "LIDAR_TOP")
    camera_calib, lidar_calib = _token("calib", "CAM_FRONT"), _token("calib", "LIDAR_TOP")
    camera_pose, lidar_pose = _token("pose", "camera"), _token("pose", "lidar")
    camera_token, lidar_token = _token("sd", "CAM_FRONT"), _token("sd", "LIDAR_TOP")
    map_token = _token("map")
    camera_file = f"samples/CAM_FRONT/n000-synthetic__CAM_FRONT__{CAMERA_TIMESTAMP}.jpg"
    lidar_file = f"samples/LIDAR_TOP/n000-synthetic__LIDAR_TOP__{LIDAR_TIMESTAMP}.pcd.bin"
    map_file = f"maps/{map_token}.png"

    categories = sorted({obj.category for obj in objects})
    category_tokens = {name: _token("category", name) for name in categories}
    camera_to_global = _camera_to_global()
    camera_rotation_global = quaternion_multiply(CAMERA_EGO_POSE[1], CAMERA_CALIBRATION[1])

    instances, annotations, previous_annotations = [], [], []
    result = SyntheticNuScenes(root, version, scene_token, sample_token, camera_token, lidar_token)
    result.previous_sample_token = previous_sample
    for obj in objects:
        instance_token, annotation_token = _token("instance", obj.name), _token("ann", obj.name)
        result.annotation_tokens[obj.name] = annotation_token
        center_global = transform_points(camera_to_global, np.array([obj.center]))[0]
        rotation_global = quaternion_multiply(camera_rotation_global, _yaw_quaternion(obj.yaw))
        current = _annotation(
            annotation_token, sample_token, instance_token, obj, center_global.tolist(), rotation_global.tolist()
        )
        first = last = annotation_token
        if obj.name in PREVIOUS_MOTION:
            shift, turn = PREVIOUS_MOTION[obj.name]
            turned = quaternion_multiply([np.cos(turn / 2), 0.0, 0.0, np.sin(turn / 2)], rotation_global)
            if obj.name == NEGATED_IN_PREVIOUS:
                turned = -turned
            first = _token("ann", obj.name, "previous")
            result.previous_annotation_tokens[obj.name] = first
            before = _annotation(
                first, previous_sample, instance_token, obj, (center_global - shift).tolist(), turned.tolist()
            )
            before["next"], current["prev"] = annotation_token, first
            previous_annotations.append(before)
        annotations.append(current)
        instances.append(
            {
                "token": instance_token,
                "category_token": category_tokens[obj.category],
                "nbr_annotations": 2 if first != last else 1,
                "first_annotation_token": first,
                "last_annotation_token": last,
            }
        )

    def pose(token: str, stamp: int, translation: list[float], rotation: list[float]) -> dict[str, object]:
        return {"token": token, "timestamp": stamp, "translation": translation, "rotation": rotation}

    previous_camera = _token("sd", "CAM_FRONT", "previous")
    result.previous_camera_token = previous_camera
    previous_file = f"samples/CAM_FRONT/n000-synthetic__CAM_FRONT__{PREVIOUS_TIMESTAMP}.jpg"
    ego_t, ego_r = CAMERA_EGO_POSE
    sample_data = [
        _sample_data(camera_token, sample_token, camera_pose, camera_calib, CAMERA_TIMESTAMP, camera_file, True),
        _sample_data(lidar_token, sample_token, lidar_pose, lidar_calib, LIDAR_TIMESTAMP, lidar_file, True),
        _sample_data(
            previous_camera,
            previous_sample,
            _token("pose", "previous"),
            camera_calib,
            PREVIOUS_TIMESTAMP,
            previous_file,
            True,
        ),
    ]
    poses = [
        pose(camera_pose, CAMERA_TIMESTAMP, *CAMERA_EGO_POSE),
        pose(lidar_pose, LIDAR_TIMESTAMP, *LIDAR_EGO_POSE),
        pose(_token("pose", "previous"), PREVIOUS_TIMESTAMP, [ego_t[0] - 4.0, ego_t[1] - 2.0, 0.0], list(ego_r)),
    ]
    image_files = [camera_file, previous_file]
    for fraction in NON_KEY_FRACTIONS:
        stamp = PREVIOUS_TIMESTAMP + int(fraction * (CAMERA_TIMESTAMP - PREVIOUS_TIMESTAMP))
        token, pose_token = _token("sd", "CAM_FRONT", fraction), _token("pose", "camera", fraction)
        file = f"sweeps/CAM_FRONT/n000-synthetic__CAM_FRONT__{stamp}.jpg"
        sample_data.append(_sample_data(token, sample_token, pose_token, camera_calib, stamp, file, False))
        back = (1.0 - min(fraction, 1.0)) * np.array([4.0, 2.0, 0.0])
        poses.append(pose(pose_token, stamp, (np.array(ego_t) - back).tolist(), list(ego_r)))
        result.non_key_camera_tokens.append(token)
        image_files.append(file)

    tables: dict[str, list[dict[str, Any]]] = {
        "category": [{"token": category_tokens[n], "name": n, "description": n} for n in categories],
        "attribute": [],
        "visibility": [{"token": t, "level": level, "description": f"visibility {level}"} for t, level in VISIBILITY],
        "instance": instances,
        "sensor": [
            {"token": camera_sensor, "channel": "CAM_FRONT", "modality": "camera"},
            {"token": lidar_sensor, "channel": "LIDAR_TOP", "modality": "lidar"},
        ],
        "calibrated_sensor": [
            {
                "token": camera_calib,
                "sensor_token": camera_sensor,
                "translation": CAMERA_CALIBRATION[0],
                "rotation": CAMERA_CALIBRATION[1],
                "camera_intrinsic": INTRINSIC,
            },
            {
                "token": lidar_calib,
                "sensor_token": lidar_sensor,
                "translation": LIDAR_CALIBRATION[0],
                "rotation": LIDAR_CALIBRATION[1],
                "camera_intrinsic": [],
            },
        ],
        "ego_pose": poses,
        "log": [
            {
                "token": log_token,
                "logfile": "n000-synthetic",
                "vehicle": "n000",
                "date_captured": "2018-07-24",
                "location": "singapore-onenorth",
            }
        ],
        "scene": [
            {
                "token": scene_token,
                "log_token": log_token,
                "nbr_samples": 2,
                "first_sample_token": previous_sample,
                "last_sample_token": sample_token,
                "name": "scene-0001",
                "description": "synthetic scene for tests",
            }
        ],
        "sample": [
            {
                "token": previous_sample,
                "timestamp": PREVIOUS_TIMESTAMP,
                "prev": "",
                "next": sample_token,
                "scene_token": scene_token,
            },
            {
                "token": sample_token,
                "timestamp": CAMERA_TIMESTAMP,
                "prev": previous_sample,
                "next": "",
                "scene_token": scene_token,
            },
        ],
        "sample_data": sample_data,
        "sample_annotation": previous_annotations + annotations,
        "map": [{"category": "semantic_prior", "token": map_token, "filename": map_file, "log_tokens": [log_token]}],
    }
    for name, records in tables.items():
        (tables_dir / f"{name}.json").write_text(json.dumps(records, indent=1))

    (root / "maps").mkdir(parents=True, exist_ok=True)
    Image.new("L", (20, 20), 255).save(root / map_file)
    for file in image_files:
        (root / file).parent.mkdir(parents=True, exist_ok=True)
        Image.new("RGB", IMAGE_SIZE, (90, 110, 120)).save(root / file, quality=70)

    placed = []
    for obj in objects:
        points = _points_inside(obj, rng) if obj.lidar_points else np.zeros((0, 3))
        result.placed_points[obj.name] = points
        placed.append(points)
    result.margin_points = backproject(MARGIN_PIXELS, np.full(len(MARGIN_PIXELS), 6.0), INTRINSIC)
    placed += [result.margin_points, clutter_points(background_points, rng)]
    camera_points = np.concatenate(placed)
    lidar_points = transform_points(_camera_to_lidar(), camera_points)
    rows = np.zeros((len(lidar_points), 5), dtype=np.float32)
    rows[:, :3] = lidar_points
    rows[:, 3] = rng.uniform(0, 100, size=len(rows))
    rows[:, 4] = rng.integers(0, 32, size=len(rows))
    result.lidar_file = root / lidar_file
    if write_lidar:
        result.lidar_file.parent.mkdir(parents=True, exist_ok=True)
        rows.tofile(result.lidar_file)
    return result


if __name__ == "__main__":
    import sys

    written = write_synthetic_nuscenes(sys.argv[1])
    print(f"synthetic nuScenes {written.version} under {written.root}")
