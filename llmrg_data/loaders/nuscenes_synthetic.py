"""A tiny but complete nuScenes dataroot, written from objects placed in the camera frame.

Used by the tests and the LiDAR benchmark: all 13 tables (a non-empty ``map.json`` whose
``log_tokens`` cover the log, and its map PNG), one scene with one sample, a CAM_FRONT JPEG and
a LIDAR_TOP ``.pcd.bin`` (float32 rows ``x, y, z, intensity, ring``), loadable with
``NuScenes(version=..., dataroot=...)``. The camera and LiDAR have different ego poses (the
sensors fire at different times), so the LiDAR -> camera chain is exercised in full.

    scene = write_synthetic_nuscenes(root, objects=default_objects())
    scene.camera_token, scene.lidar_token, scene.annotation_tokens["car_ahead"]
    scene.placed_points["car_ahead"]     # camera-frame points written inside that object
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from llmrg_data.geometry import pose_matrix, quaternion_multiply, transform_points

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
    annotation_tokens: dict[str, str] = field(default_factory=dict)
    placed_points: dict[str, npt.NDArray[np.float64]] = field(default_factory=dict)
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


def matrix_to_quaternion(matrix: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Unit quaternion ``w, x, y, z`` of a 3x3 rotation matrix (Shepperd's method)."""
    m = np.asarray(matrix, dtype=np.float64)
    trace = np.trace(m)
    if trace > 0:
        s = 2.0 * np.sqrt(1.0 + trace)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    out = np.array(q)
    out /= np.linalg.norm(out)
    return -out if out[0] < 0 else out


def _points_inside(obj: PlacedObject, rng: np.random.Generator) -> npt.NDArray[np.float64]:
    """``obj.lidar_points`` camera-frame points strictly inside the object (box shrunk to 70 %)."""
    w, length, h = obj.size
    local = rng.uniform(-0.35, 0.35, size=(obj.lidar_points, 3)) * np.array([length, w, h])
    rotation = pose_matrix(obj.center, _yaw_quaternion(obj.yaw))
    return transform_points(rotation, local)


def _background_points(count: int, rng: np.random.Generator) -> npt.NDArray[np.float64]:
    """Camera-frame clutter that no 2D box of :func:`default_objects` contains.

    Far points high above the horizon (inside the image, above every box), points behind the
    camera, points closer than 1 m and points left and right of the image.
    """
    if count <= 0:
        return np.zeros((0, 3))
    kinds = rng.integers(0, 4, size=count)
    points = np.empty((count, 3))
    z = rng.uniform(30.0, 60.0, size=count)
    points[:, 0] = rng.uniform(-0.5, 0.5, size=count) * z
    points[:, 1] = -rng.uniform(0.30, 0.37, size=count) * z  # v about 20-110 px: above every box
    points[:, 2] = z
    behind = kinds == 1
    points[behind, 2] = -rng.uniform(1.0, 30.0, size=behind.sum())
    near = kinds == 2
    points[near, 2] = rng.uniform(0.2, 0.9, size=near.sum())
    points[near, 0] = rng.uniform(-0.1, 0.1, size=near.sum())
    points[near, 1] = rng.uniform(-0.1, 0.1, size=near.sum())
    side = kinds == 3
    points[side, 0] = np.sign(rng.uniform(-1, 1, size=side.sum())) * 2.0 * points[side, 2]  # |u - cx| ~ 2.5 fx
    return points


def write_synthetic_nuscenes(
    root: str | Path,
    objects: list[PlacedObject] | None = None,
    version: str = VERSION,
    background_points: int = 200,
    seed: int = 0,
    write_lidar: bool = True,
) -> SyntheticNuScenes:
    """Write the tables, the map, the image and the point cloud under ``root``; return the tokens."""
    from PIL import Image

    root = Path(root)
    objects = default_objects() if objects is None else objects
    rng = np.random.default_rng(seed)
    tables_dir = root / version
    tables_dir.mkdir(parents=True, exist_ok=True)

    log_token, scene_token, sample_token = _token("log"), _token("scene"), _token("sample")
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

    instances, annotations = [], []
    result = SyntheticNuScenes(root, version, scene_token, sample_token, camera_token, lidar_token)
    for obj in objects:
        instance_token, annotation_token = _token("instance", obj.name), _token("ann", obj.name)
        result.annotation_tokens[obj.name] = annotation_token
        center_global = transform_points(camera_to_global, np.array([obj.center]))[0]
        rotation_global = quaternion_multiply(camera_rotation_global, _yaw_quaternion(obj.yaw))
        instances.append(
            {
                "token": instance_token,
                "category_token": category_tokens[obj.category],
                "nbr_annotations": 1,
                "first_annotation_token": annotation_token,
                "last_annotation_token": annotation_token,
            }
        )
        annotations.append(
            {
                "token": annotation_token,
                "sample_token": sample_token,
                "instance_token": instance_token,
                "visibility_token": obj.visibility,
                "attribute_tokens": [],
                "translation": center_global.tolist(),
                "size": list(obj.size),
                "rotation": rotation_global.tolist(),
                "prev": "",
                "next": "",
                "num_lidar_pts": obj.lidar_points,
                "num_radar_pts": 0,
            }
        )

    tables: dict[str, list[dict[str, object]]] = {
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
        "ego_pose": [
            {
                "token": camera_pose,
                "timestamp": CAMERA_TIMESTAMP,
                "translation": CAMERA_EGO_POSE[0],
                "rotation": CAMERA_EGO_POSE[1],
            },
            {
                "token": lidar_pose,
                "timestamp": LIDAR_TIMESTAMP,
                "translation": LIDAR_EGO_POSE[0],
                "rotation": LIDAR_EGO_POSE[1],
            },
        ],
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
                "nbr_samples": 1,
                "first_sample_token": sample_token,
                "last_sample_token": sample_token,
                "name": "scene-0001",
                "description": "synthetic scene for tests",
            }
        ],
        "sample": [
            {"token": sample_token, "timestamp": CAMERA_TIMESTAMP, "prev": "", "next": "", "scene_token": scene_token}
        ],
        "sample_data": [
            {
                "token": camera_token,
                "sample_token": sample_token,
                "ego_pose_token": camera_pose,
                "calibrated_sensor_token": camera_calib,
                "timestamp": CAMERA_TIMESTAMP,
                "fileformat": "jpg",
                "is_key_frame": True,
                "height": IMAGE_SIZE[1],
                "width": IMAGE_SIZE[0],
                "filename": camera_file,
                "prev": "",
                "next": "",
            },
            {
                "token": lidar_token,
                "sample_token": sample_token,
                "ego_pose_token": lidar_pose,
                "calibrated_sensor_token": lidar_calib,
                "timestamp": LIDAR_TIMESTAMP,
                "fileformat": "pcd",
                "is_key_frame": True,
                "height": 0,
                "width": 0,
                "filename": lidar_file,
                "prev": "",
                "next": "",
            },
        ],
        "sample_annotation": annotations,
        "map": [{"category": "semantic_prior", "token": map_token, "filename": map_file, "log_tokens": [log_token]}],
    }
    for name, records in tables.items():
        (tables_dir / f"{name}.json").write_text(json.dumps(records, indent=1))

    (root / "maps").mkdir(parents=True, exist_ok=True)
    Image.new("L", (20, 20), 255).save(root / map_file)
    (root / camera_file).parent.mkdir(parents=True, exist_ok=True)
    Image.new("RGB", IMAGE_SIZE, (90, 110, 120)).save(root / camera_file, quality=70)

    placed = []
    for obj in objects:
        points = _points_inside(obj, rng) if obj.lidar_points else np.zeros((0, 3))
        result.placed_points[obj.name] = points
        placed.append(points)
    placed.append(_background_points(background_points, rng))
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
