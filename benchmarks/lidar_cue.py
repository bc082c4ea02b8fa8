"""Benchmark: the LiDAR cue for 50 boxes in one frame, against the devkit path called per box.

    python benchmarks/lidar_cue.py --devkit-python /path/to/oracle-venv/bin/python [--boxes 50] [--points 34720]

Ours: ``lidar_cues_for_boxes`` reads the sweep once, maps it into the camera with one 4x4
float64 matrix, keeps the points ``map_pointcloud_to_image`` keeps (depth > 1 m, 1 px margin)
and tests every point against every box in one mask, then takes per-box medians.
Baseline, on the same frame and boxes: for each box, the devkit's
``NuScenesExplorer.map_pointcloud_to_image`` (read, four transforms, projection), the points
inside the box, back-projected to 3D from their depths, and their median. The devkit pins
numpy < 2, so the baseline runs in its own interpreter (``--devkit-python``; .ci/run builds one,
see tests/nuscenes_oracle/build.sh), timed inside that process the same way (best of
``--repeat``). The frame is a synthetic nuScenes (llmrg_data.loaders.nuscenes_synthetic) with a
full-size sweep (34,720 points, as nuScenes' LIDAR_TOP). Both give the same counts; the script
checks it.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import tempfile
from pathlib import Path

import numpy as np
from _timing import best

DEVKIT_SIDE = r"""
import contextlib, io, json, sys, time
import numpy as np
from nuscenes.nuscenes import NuScenes, NuScenesExplorer
root, version, camera, lidar, boxes_file, repeat = sys.argv[1:7]
boxes = np.array(json.load(open(boxes_file)))
nusc = NuScenes(version=version, dataroot=root, verbose=False)
explorer = NuScenesExplorer(nusc)
sd = nusc.get("sample_data", camera)
k_inv = np.linalg.inv(np.array(nusc.get("calibrated_sensor", sd["calibrated_sensor_token"])["camera_intrinsic"]))

def per_box():
    centroids = np.full((len(boxes), 3), np.nan)
    counts = np.zeros(len(boxes), dtype=np.int64)
    for index, (x, y, w, h) in enumerate(boxes):
        with contextlib.redirect_stdout(io.StringIO()):
            points, depths, _ = explorer.map_pointcloud_to_image(lidar, camera)
        inside = (points[0] >= x) & (points[0] <= x + w) & (points[1] >= y) & (points[1] <= y + h)
        counts[index] = inside.sum()
        if counts[index]:
            pixels = np.vstack([points[:2, inside], np.ones(inside.sum())])
            centroids[index] = np.median(((k_inv @ pixels) * depths[inside]).T, axis=0)
    return centroids, counts

centroids, counts = per_box()
times = []
for _ in range(int(repeat)):
    start = time.perf_counter(); per_box(); times.append(time.perf_counter() - start)
print(json.dumps({"seconds": min(times), "counts": counts.tolist(), "centroids": centroids.tolist()}))
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--devkit-python", required=True, help="a Python with nuscenes-devkit 1.2.0 (numpy < 2)")
    parser.add_argument("--boxes", type=int, default=50)
    parser.add_argument("--points", type=int, default=34720)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()

    from llmrg_data.loaders.nuscenes_frames import lidar_cues_for_boxes
    from llmrg_data.loaders.nuscenes_synthetic import write_synthetic_nuscenes
    from llmrg_data.loaders.nuscenes_tables import NuScenesTables

    work = Path(tempfile.mkdtemp())
    scene = write_synthetic_nuscenes(work / "nusc", background_points=args.points)
    tables = NuScenesTables.read(scene.root, scene.version, [scene.camera_token], lidar=True)
    rng = np.random.default_rng(0)
    xy = rng.uniform([0, 0], [1400, 700], size=(args.boxes, 2))
    boxes = np.column_stack([xy, rng.uniform(20, 200, size=(args.boxes, 2))])
    (work / "boxes.json").write_text(json.dumps(boxes.tolist()))

    def ours() -> tuple[np.ndarray, np.ndarray]:
        return lidar_cues_for_boxes(tables, scene.camera_token, boxes)

    our_centroids, our_counts = ours()
    ours_s = best(ours, args.repeat)
    argv = [args.devkit_python, "-c", DEVKIT_SIDE, str(scene.root), scene.version, scene.camera_token]
    argv += [scene.lidar_token, str(work / "boxes.json"), str(args.repeat)]
    devkit = json.loads(
        subprocess.run(argv, check=True, capture_output=True, text=True).stdout.strip().splitlines()[-1]
    )
    dev_counts, dev_centroids = np.array(devkit["counts"]), np.array(devkit["centroids"])
    same = np.array_equal(our_counts, dev_counts)
    finite = ~np.isnan(our_centroids[:, 0])
    gap = float(np.abs(our_centroids[finite] - dev_centroids[finite]).max()) if finite.any() else 0.0
    print(f"frame: {args.points:,} LiDAR points, {args.boxes} boxes, {int(our_counts.sum()):,} point-box hits")
    print(f"same counts as the devkit path: {same}; largest centroid difference {gap * 1000:.2f} mm (float32 devkit)")
    print(f"ours (one projection, one mask):   {ours_s * 1000:8.2f} ms")
    print(f"devkit map_pointcloud_to_image x{args.boxes}: {devkit['seconds'] * 1000:8.2f} ms")
    print(f"speed-up: {devkit['seconds'] / ours_s:.1f}x")
    if not same:
        raise SystemExit("the counts differ from the devkit's")


if __name__ == "__main__":
    main()
