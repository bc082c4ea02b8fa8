"""Benchmark: the LiDAR cue for 50 boxes in one frame, against the devkit path called per box.

    python benchmarks/lidar_cue.py [--boxes 50] [--points 34720] [--repeat 5]

Ours: ``lidar_cues_for_boxes`` reads the sweep once, maps it into the camera with one 4x4
float64 matrix and tests every point against every box in one mask, then takes per-box medians.
Baseline, measured in the same run on the same frame: for each box, the devkit's
``NuScenesExplorer.map_pointcloud_to_image`` (read, four transforms, projection), the points
inside the box, back-projected to 3D from their depths, and their median. The frame is a
synthetic nuScenes (llmrg_data.loaders.nuscenes_synthetic) with a full-size sweep (34,720
points, as nuScenes' LIDAR_TOP). Both give the same counts; the script checks it.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import tempfile
from pathlib import Path

import numpy as np
from _timing import best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--boxes", type=int, default=50)
    parser.add_argument("--points", type=int, default=34720)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()

    from nuscenes.nuscenes import NuScenes, NuScenesExplorer

    from llmrg_data.loaders.nuscenes import lidar_cues_for_boxes
    from llmrg_data.loaders.nuscenes_synthetic import write_synthetic_nuscenes

    root = Path(tempfile.mkdtemp()) / "nusc"
    scene = write_synthetic_nuscenes(root, background_points=args.points)
    nusc = NuScenes(version=scene.version, dataroot=str(root), verbose=False)
    explorer = NuScenesExplorer(nusc)
    camera = nusc.get("sample_data", scene.camera_token)
    intrinsic = np.array(nusc.get("calibrated_sensor", camera["calibrated_sensor_token"])["camera_intrinsic"])
    k_inv = np.linalg.inv(intrinsic)
    rng = np.random.default_rng(0)
    xy = rng.uniform([0, 0], [1400, 700], size=(args.boxes, 2))
    boxes = np.column_stack([xy, rng.uniform(20, 200, size=(args.boxes, 2))])

    def ours() -> tuple[np.ndarray, np.ndarray]:
        return lidar_cues_for_boxes(nusc, scene.camera_token, boxes)

    def devkit_per_box() -> tuple[np.ndarray, np.ndarray]:
        centroids = np.full((len(boxes), 3), np.nan)
        counts = np.zeros(len(boxes), dtype=np.int64)
        for index, (x, y, w, h) in enumerate(boxes):
            with contextlib.redirect_stdout(io.StringIO()):
                points, depths, _ = explorer.map_pointcloud_to_image(scene.lidar_token, scene.camera_token)
            inside = (points[0] >= x) & (points[0] <= x + w) & (points[1] >= y) & (points[1] <= y + h)
            counts[index] = inside.sum()
            if counts[index]:
                pixels = np.vstack([points[:2, inside], np.ones(inside.sum())])
                xyz = (k_inv @ pixels) * depths[inside]
                centroids[index] = np.median(xyz.T, axis=0)
        return centroids, counts

    our_centroids, our_counts = ours()
    dev_centroids, dev_counts = devkit_per_box()
    # the devkit drops points within 1 px of the image border; boxes here stay 1 px inside it
    same = np.array_equal(our_counts, dev_counts)
    finite = ~np.isnan(our_centroids[:, 0])
    gap = float(np.abs(our_centroids[finite] - dev_centroids[finite]).max()) if finite.any() else 0.0
    ours_s = best(ours, args.repeat)
    devkit_s = best(devkit_per_box, args.repeat)
    print(f"frame: {args.points:,} LiDAR points, {args.boxes} boxes, {int(our_counts.sum()):,} point-box hits")
    print(f"same counts as the devkit path: {same}; largest centroid difference {gap * 1000:.2f} mm (float32 devkit)")
    print(f"ours (one projection, one mask):   {ours_s * 1000:8.2f} ms")
    print(f"devkit map_pointcloud_to_image x{args.boxes}: {devkit_s * 1000:8.2f} ms")
    print(f"speed-up: {devkit_s / ours_s:.1f}x")


if __name__ == "__main__":
    main()
