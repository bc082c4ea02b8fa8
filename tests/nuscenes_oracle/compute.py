"""The devkit's values on the project's synthetic nuScenes, for tests/llmrg_data/test_nuscenes_oracle.py.

    ORACLE_PYTHON tests/nuscenes_oracle/compute.py FIXTURE_ROOT OUT.json

Runs in its own environment with nuscenes-devkit 1.2.0 (it pins numpy < 2; build.sh beside this
file makes one), never imports llmrg_data. FIXTURE_ROOT is what
``python -m llmrg_data.loaders.nuscenes_synthetic FIXTURE_ROOT`` wrote; the sha256 of each of its
files goes into OUT.json so the tests can tell that they regenerated the very same fixture.

For every CAM_FRONT frame (key and non-key): ``get_boxes`` (global frame), ``get_sample_data``
with ``BoxVisibility.NONE`` and ``ANY`` (camera frame), the 2D box of the export script's rule on
each camera-frame box (``view_points`` + ``post_process_coords``, float64 as the devkit computes
it), and ``get_2d_boxes`` itself on the key frames; ``map_pointcloud_to_image`` of the sample's
LIDAR_TOP sweep into each frame (the devkit's float32 pixels and depths) beside a float64 replay
of its chain (pyquaternion matrices) with the indices of the points its mask keeps.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import sys
from pathlib import Path

import numpy as np
from nuscenes.nuscenes import NuScenes, NuScenesExplorer
from nuscenes.scripts import export_2d_annotations_as_json as export
from nuscenes.utils.data_classes import Box
from nuscenes.utils.geometry_utils import BoxVisibility, transform_matrix, view_points
from pyquaternion import Quaternion


def box_record(box) -> dict:  # type: ignore[no-untyped-def]
    return {
        "token": box.token,
        "name": box.name,
        "center": box.center.tolist(),
        "wlh": box.wlh.tolist(),
        "rotation": box.orientation.elements.tolist(),
        "corners": box.corners().T.tolist(),
    }


def export_rule(box, intrinsic: np.ndarray, size: tuple[int, int]) -> list[float] | None:  # type: ignore[no-untyped-def]
    """The export script's 2D box of one camera-frame box, as get_2d_boxes computes it."""
    corners = box.corners()
    corners = corners[:, np.argwhere(corners[2, :] > 0).flatten()]
    coords = view_points(corners, intrinsic, True).T[:, :2].tolist()
    if len(coords) < 3:
        return None
    final = export.post_process_coords(coords, size)
    return None if final is None else [float(v) for v in final]


def lidar_record(nusc: NuScenes, lidar_token: str, camera_token: str) -> dict:
    explorer = NuScenesExplorer(nusc)
    with contextlib.redirect_stdout(io.StringIO()):
        points, depths, _ = explorer.map_pointcloud_to_image(lidar_token, camera_token)
    lidar, camera = nusc.get("sample_data", lidar_token), nusc.get("sample_data", camera_token)
    chain = np.eye(4)
    for record, inverse in (
        (nusc.get("calibrated_sensor", lidar["calibrated_sensor_token"]), False),
        (nusc.get("ego_pose", lidar["ego_pose_token"]), False),
        (nusc.get("ego_pose", camera["ego_pose_token"]), True),
        (nusc.get("calibrated_sensor", camera["calibrated_sensor_token"]), True),
    ):
        chain = transform_matrix(record["translation"], Quaternion(record["rotation"]), inverse) @ chain
    raw = np.fromfile(Path(nusc.dataroot) / lidar["filename"], dtype=np.float32).reshape(-1, 5)[:, :3]
    xyz = chain[:3, :3] @ raw.astype(np.float64).T + chain[:3, 3:4]
    intrinsic = np.array(nusc.get("calibrated_sensor", camera["calibrated_sensor_token"])["camera_intrinsic"])
    uv = view_points(xyz, intrinsic, normalize=True)
    width, height = camera["width"], camera["height"]
    mask = (xyz[2] > 1.0) & (uv[0] > 1) & (uv[0] < width - 1) & (uv[1] > 1) & (uv[1] < height - 1)
    return {
        "lidar_token": lidar_token,
        "devkit_uv": points[:2].T.tolist(),
        "devkit_depths": depths.tolist(),
        "replay_indices": np.flatnonzero(mask).tolist(),
        "replay_uv": uv[:2, mask].T.tolist(),
        "replay_xyz": xyz[:, mask].T.tolist(),
    }


def random_boxes(count: int = 2000, seed: int = 6) -> dict:
    """The export rule on random camera-frame boxes (many cut by the border or crossing the image plane)."""
    rng = np.random.default_rng(seed)
    intrinsic = np.array([[1266.417, 0.0, 816.267], [0.0, 1266.417, 491.507], [0.0, 0.0, 1.0]])
    corners, boxes = [], []
    for _ in range(count):
        q = rng.normal(size=4)
        box = Box(
            [rng.uniform(-15, 15), rng.uniform(-2, 3), rng.uniform(-4, 20)], rng.uniform(0.5, 6, 3), Quaternion(q)
        )
        try:
            expected = export_rule(box, intrinsic, (1600, 900))
        except AttributeError:  # shapely's intersection degenerated to a line or point: the devkit itself fails
            continue
        corners.append(box.corners().T.tolist())
        boxes.append(expected)
    return {"intrinsic": intrinsic.tolist(), "size": [1600, 900], "corners": corners, "box_2d": boxes}


def geometry_cases(seed: int = 3) -> dict:
    """pyquaternion and the devkit's geometry helpers on random inputs (for llmrg_data.geometry and llmrg_data.quaternions)."""
    rng = np.random.default_rng(seed)
    quaternions = rng.normal(size=(50, 4))
    others = rng.normal(size=(50, 4))
    translations = rng.uniform(-100, 100, size=(50, 3))
    points = rng.uniform(-20, 20, size=(3, 40)) + np.array([[0], [0], [25]])
    view = np.array([[1266.417, 0.0, 816.267], [0.0, 1266.417, 491.507], [0.0, 0.0, 1.0]])
    sizes = rng.uniform(0.5, 6, size=(50, 3))
    amounts = rng.uniform(0, 1, size=50)
    return {
        "quaternions": quaternions.tolist(),
        "others": others.tolist(),
        "translations": translations.tolist(),
        "sizes": sizes.tolist(),
        "amounts": amounts.tolist(),
        "points": points.tolist(),
        "view": view.tolist(),
        "rotation_matrix": [Quaternion(q).rotation_matrix.tolist() for q in quaternions],
        "product": [(Quaternion(a) * Quaternion(b)).elements.tolist() for a, b in zip(quaternions, others)],
        "transform": [transform_matrix(t, Quaternion(q)).tolist() for t, q in zip(translations, quaternions)],
        "transform_inverse": [
            transform_matrix(t, Quaternion(q), inverse=True).tolist() for t, q in zip(translations, quaternions)
        ],
        "view_points": view_points(points, view, normalize=True).tolist(),
        "corners": [Box(t, s, Quaternion(q)).corners().T.tolist() for t, s, q in zip(translations, sizes, quaternions)],
        "slerp": [
            Quaternion.slerp(Quaternion(a), Quaternion(b), amount=float(u)).elements.tolist()
            for a, b, u in zip(quaternions, others, amounts)
        ],
    }


def main() -> None:
    root, out = Path(sys.argv[1]), Path(sys.argv[2])
    version = next(p.name for p in root.iterdir() if p.is_dir() and p.name.startswith("v1.0"))
    nusc = NuScenes(version=version, dataroot=str(root), verbose=False)
    export.nusc = nusc  # get_2d_boxes reads the module's global
    files = sorted(p for p in root.rglob("*") if p.is_file() and p.suffix in (".json", ".bin"))
    result: dict = {
        "devkit": "nuscenes-devkit 1.2.0",
        "numpy": np.__version__,
        "version": version,
        "sha256": {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in files},
        "frames": {},
        "random_boxes": random_boxes(),
        "geometry": geometry_cases(),
    }
    for sd in nusc.sample_data:
        if sd["channel"] != "CAM_FRONT":
            continue
        token = sd["token"]
        _, boxes_none, intrinsic = nusc.get_sample_data(token, box_vis_level=BoxVisibility.NONE)
        _, boxes_any, _ = nusc.get_sample_data(token, box_vis_level=BoxVisibility.ANY)
        size = (sd["width"], sd["height"])
        frame = {
            "is_key_frame": sd["is_key_frame"],
            "get_boxes": [box_record(b) for b in nusc.get_boxes(token)],
            "camera_boxes": [{**box_record(b), "box_2d": export_rule(b, intrinsic, size)} for b in boxes_none],
            "visible_any": [b.token for b in boxes_any],
        }
        if sd["is_key_frame"]:
            records = export.get_2d_boxes(token, ["", "1", "2", "3", "4"])
            frame["get_2d_boxes"] = [
                {"token": r["sample_annotation_token"], "bbox_corners": [float(v) for v in r["bbox_corners"]]}
                for r in records
            ]
        lidar_token = nusc.get("sample", sd["sample_token"])["data"].get("LIDAR_TOP")
        if lidar_token:
            frame["lidar"] = lidar_record(nusc, lidar_token, token)
        result["frames"][token] = frame
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result))
    print(f"devkit oracle: {len(result['frames'])} CAM_FRONT frames -> {out}")


if __name__ == "__main__":
    main()
