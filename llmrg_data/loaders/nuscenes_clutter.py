"""The background LiDAR points of the synthetic nuScenes (:mod:`llmrg_data.loaders.nuscenes_synthetic`)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt


def background_points(count: int, rng: np.random.Generator) -> npt.NDArray[np.float64]:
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
