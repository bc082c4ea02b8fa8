"""3D positions for the reasoning prompt, from one declared source (``position_source``).

    position_of(candidate, "lidar")        # [right, ahead, distance] m from lidar_centroid only
    position_of(candidate, "gt")           # ... from the annotated centre center_3d only
    frames = LidarFrames(data_root)
    frames.add_cues(row, detections)       # lidar_centroid / lidar_points of the detector's boxes

- ``lidar``: the LiDAR cue, ``lidar_centroid``: the per-axis median of the sweep's points
  (deeper than 1 m) whose pixels fall in the 2D box, camera frame. The distance is that point's
  norm. Data candidates carry it when prepared with ``--lidar``; detections get it here, from the
  row's own sweep (``lidar_path``, ``lidar_to_camera``, ``camera_intrinsic``), never from a data
  candidate they overlap. ``center_3d`` and ``distance`` are not read.
- ``gt``: the annotated 3D centre ``center_3d`` and ``distance`` (data candidates only: ground
  truth). ``lidar_centroid`` is not read.
- ``none``: no 3D column.

The median is a robust centre of what the box sees: points of the frustum in front of and behind
the object count too (a car seen through a gap, a pedestrian against a wall), so it is not the
object's 3D centre, and a box with no point has no position (``None`` in the prompt).
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from llmrg_data.errors import InputError

POSITION_SOURCES = ("none", "lidar", "gt")
MIN_LIDAR_DEPTH = 1.0  # metres, as prepare nuscenes --lidar and the devkit's map_pointcloud_to_image


def position_of(candidate: Mapping[str, Any], source: str) -> list[float | None]:
    """``[right, ahead, distance]`` in metres of a candidate from ``source`` (``lidar`` or ``gt``) alone."""
    if source == "lidar":
        point, distance = candidate.get("lidar_centroid"), None
    elif source == "gt":
        point, distance = candidate.get("center_3d"), candidate.get("distance")
    else:
        raise ValueError(f"position_source must be 'lidar' or 'gt' here, got {source!r}")
    if point is not None and len(point) >= 3:
        right, ahead = float(point[0]), float(point[2])
        if distance is None:
            distance = math.sqrt(sum(float(v) ** 2 for v in point[:3]))
        return [right, ahead, float(distance)]
    return [None, None, None if distance is None else float(distance)]


def check_lidar_candidates(row: Mapping[str, Any], candidates: Sequence[Mapping[str, Any]]) -> None:
    """InputError when data candidates were prepared without LiDAR cues (``lidar_points`` null on all)."""
    if candidates and all(c.get("lidar_points") is None for c in candidates):
        raise InputError(
            None,
            f"sample {row['sample_id']}: position_source = 'lidar' but its candidates have no LiDAR cue "
            "(lidar_points is null): prepare the data with `llmrg-data prepare nuscenes --lidar`",
        )


class LidarFrames:
    """The rows' LiDAR sweeps in the camera frame (a few recent frames kept), for cues of any boxes."""

    def __init__(self, root: str | Path, keep: int = 4) -> None:
        self.root = Path(root)
        self.keep = keep
        self._points: OrderedDict[str, Any] = OrderedDict()
        self._lock = threading.Lock()

    def points(self, row: Mapping[str, Any]) -> Any:
        """The row's sweep as camera-frame points (N, 3), float64."""
        import numpy as np

        from llmrg_data import geometry
        from llmrg_data.loaders.nuscenes import read_point_cloud

        if not row.get("lidar_path") or row.get("lidar_to_camera") is None:
            raise InputError(
                None,
                f"sample {row['sample_id']}: position_source = 'lidar' with detector candidates needs the row's "
                "lidar_path and lidar_to_camera: prepare the data with `llmrg-data prepare nuscenes --lidar`",
            )
        key = f"{row['lidar_path']}\x00{row['lidar_to_camera']}"
        with self._lock:
            if key in self._points:
                self._points.move_to_end(key)
                return self._points[key]
        matrix = np.asarray(row["lidar_to_camera"], dtype=np.float64)
        if matrix.shape != (4, 4):
            raise InputError(None, f"sample {row['sample_id']}: lidar_to_camera is not 4x4 (shape {matrix.shape})")
        points = geometry.transform_points(matrix, read_point_cloud(self.root / row["lidar_path"]))
        with self._lock:
            self._points[key] = points
            while len(self._points) > self.keep:
                self._points.popitem(last=False)
        return points

    def add_cues(self, row: Mapping[str, Any], candidates: list[dict[str, Any]]) -> None:
        """Set ``lidar_centroid`` (None where no point) and ``lidar_points`` on each candidate, from its box."""
        import numpy as np

        from llmrg_data import geometry

        if not candidates:
            return
        if row.get("camera_intrinsic") is None:
            raise InputError(None, f"sample {row['sample_id']}: LiDAR cues need the row's camera_intrinsic")
        centroids, counts = geometry.lidar_cues_for_boxes(
            self.points(row),
            np.asarray(row["camera_intrinsic"], dtype=np.float64),
            np.array([c["box"] for c in candidates], dtype=np.float64),
            MIN_LIDAR_DEPTH,
            image_size=(float(row["image_width"]), float(row["image_height"])),
        )
        for candidate, centroid, count in zip(candidates, centroids, counts):
            candidate["lidar_points"] = int(count)
            candidate["lidar_centroid"] = None if count == 0 else [float(v) for v in centroid]
