"""Camera geometry in plain numpy: poses, projections, 2D boxes of 3D boxes, LiDAR cues
(quaternions: :mod:`llmrg_data.quaternions`).

Everything is float64 and vectorised; conventions follow nuScenes (quaternions ``w, x, y, z``,
box sizes ``w, l, h``, camera frame x right / y down / z forward, row-vector point arrays).

    T = pose_matrix(translation, rotation)                  # (4, 4): child frame -> parent frame
    T_inv = pose_matrix(translation, rotation, inverse=True)
    xyz = transform_points(T, points)                       # (N, 3) -> (N, 3)
    uvz = view_points(points_3xn, intrinsic, normalize=True)  # the devkit's view_points, (3, N)
    corners = box_corners(centers, sizes, rotations)        # (M, 8, 3), the devkit's corner order
    boxes = project_boxes_2d(corners, intrinsic, w, h)      # (M, 4) xywh, NaN rows where not visible
    inside = points_in_boxes_2d(uv, boxes)                  # (M, N) bool
    centroids, counts = lidar_cues(points_cam, uv, boxes)   # (M, 3) medians, (M,) counts
    centroids, counts = lidar_cues_for_boxes(points_cam, intrinsic, boxes)  # projects the points itself
    keep = in_image_mask(uv, w, h, margin=IMAGE_MARGIN)     # the devkit's 1 < u < W - 1, 1 < v < H - 1

The 2D-box rule (:func:`box_2d_from_corners`) is the nuScenes devkit's own rule from
``export_2d_annotations_as_json``: project the box corners that lie in front of the camera
(``z > 0``), take their convex hull, intersect it with the image rectangle ``[0, W] x [0, H]``
and return the bounds of the intersection. A box cut off by the image border thus gets its
visible part; a box crossing the image plane (some corners behind the camera) is boxed from its
in-front corners only. A box with no in-front corners, or whose hull misses the image, has no
2D box.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from llmrg_data.quaternions import FloatArray, positive_w, quaternion_multiply, quaternion_to_matrix

IMAGE_MARGIN = 1.0  # pixels: map_pointcloud_to_image keeps 1 < u < W - 1 and 1 < v < H - 1

# Corner order of nuscenes.utils.data_classes.Box.corners(): x along the length, y along the
# width, z up; the first four corners face forward (+x), the last four backward.
_CORNER_SIGNS = np.array(
    [
        [1, 1, 1, 1, -1, -1, -1, -1],  # x * l/2
        [1, -1, -1, 1, 1, -1, -1, 1],  # y * w/2
        [1, 1, -1, -1, 1, 1, -1, -1],  # z * h/2
    ],
    dtype=np.float64,
).T  # (8, 3)


def interpolate_linear(t: float, t0: float, t1: float, v0: npt.ArrayLike, v1: npt.ArrayLike) -> FloatArray:
    """``np.interp(t, [t0, t1], [v0, v1])`` element by element over arrays ``v0``, ``v1`` (same formula)."""
    start, end = np.asarray(v0, dtype=np.float64), np.asarray(v1, dtype=np.float64)
    if t <= t0:
        return start.copy()
    if t >= t1:
        return end.copy()
    return (end - start) / (t1 - t0) * (t - t0) + start


def pose_matrix(translation: npt.ArrayLike, rotation: npt.ArrayLike, inverse: bool = False) -> FloatArray:
    """The 4x4 transform of a pose (``child -> parent``), or its inverse (``parent -> child``).

    Same as the devkit's ``transform_matrix(translation, Quaternion(rotation), inverse)``.
    """
    t = np.asarray(translation, dtype=np.float64).reshape(3)
    r = quaternion_to_matrix(rotation)
    matrix = np.eye(4)
    if inverse:
        matrix[:3, :3] = r.T
        matrix[:3, 3] = -r.T @ t
    else:
        matrix[:3, :3] = r
        matrix[:3, 3] = t
    return matrix


def transform_points(matrix: npt.ArrayLike, points: npt.ArrayLike) -> FloatArray:
    """Apply a 4x4 transform to (N, 3) points; returns (N, 3) float64."""
    m = np.asarray(matrix, dtype=np.float64)
    p = np.asarray(points, dtype=np.float64)
    return p @ m[:3, :3].T + m[:3, 3]


def view_points(points: npt.ArrayLike, view: npt.ArrayLike, normalize: bool) -> FloatArray:
    """The devkit's ``view_points``: (3, N) points through a <=4x4 ``view``, optionally divided by depth."""
    p = np.asarray(points, dtype=np.float64)
    v = np.asarray(view, dtype=np.float64)
    if p.ndim != 2 or p.shape[0] != 3:
        raise ValueError(f"expected points of shape (3, N), got {p.shape}")
    if v.ndim != 2 or v.shape[0] > 4 or v.shape[1] > 4:
        raise ValueError(f"expected a view matrix of at most 4x4, got {v.shape}")
    pad = np.eye(4)
    pad[: v.shape[0], : v.shape[1]] = v
    out = pad[:3, :3] @ p + pad[:3, 3:4]
    if normalize:
        out = out / out[2:3, :]
    return out


def project_to_image(points: npt.ArrayLike, intrinsic: npt.ArrayLike) -> FloatArray:
    """Pixel coordinates (N, 2) of (N, 3) camera-frame points (perspective division by z)."""
    p = np.asarray(points, dtype=np.float64)
    k = np.asarray(intrinsic, dtype=np.float64)
    homogeneous = p @ k.T
    with np.errstate(divide="ignore", invalid="ignore"):
        return homogeneous[:, :2] / homogeneous[:, 2:3]


def backproject(uv: npt.ArrayLike, depth: npt.ArrayLike, intrinsic: npt.ArrayLike) -> FloatArray:
    """Camera-frame points (N, 3) of pixels (N, 2) at depths ``z`` (N,): the inverse of the projection."""
    pixels = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    z = np.asarray(depth, dtype=np.float64).reshape(-1)
    k_inv = np.linalg.inv(np.asarray(intrinsic, dtype=np.float64))
    rays = np.column_stack([pixels, np.ones(len(pixels))]) @ k_inv.T
    return rays * z[:, None]


def box_corners(centers: npt.ArrayLike, sizes: npt.ArrayLike, rotations: npt.ArrayLike) -> FloatArray:
    """Corners (M, 8, 3) of M boxes (centres (M, 3), sizes ``w, l, h`` (M, 3), quaternions (M, 4)).

    Same corners, in the same order, as the devkit's ``Box.corners()`` (transposed).
    """
    c = np.asarray(centers, dtype=np.float64).reshape(-1, 3)
    s = np.asarray(sizes, dtype=np.float64).reshape(-1, 3)
    r = quaternion_to_matrix(np.asarray(rotations, dtype=np.float64).reshape(-1, 4))
    half = np.column_stack([s[:, 1], s[:, 0], s[:, 2]]) / 2.0  # l, w, h along x, y, z
    local = _CORNER_SIGNS[None, :, :] * half[:, None, :]  # (M, 8, 3)
    return np.einsum("mij,mkj->mki", r, local) + c[:, None, :]


def transform_boxes(
    matrix: npt.ArrayLike, rotation: npt.ArrayLike, centers: npt.ArrayLike, rotations: npt.ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Move boxes by a rigid transform: ``matrix`` (4x4) and its rotation as a quaternion.

    Returns the new centres (M, 3) and orientations (M, 4, ``w, x, y, z``, sign fixed so w >= 0).
    """
    new_centers = transform_points(matrix, np.asarray(centers, dtype=np.float64).reshape(-1, 3))
    q = quaternion_multiply(np.asarray(rotation, dtype=np.float64), np.asarray(rotations, dtype=np.float64))
    q = positive_w(q / np.linalg.norm(q, axis=-1, keepdims=True))
    return new_centers, q.reshape(-1, 4)


Point = tuple[float, float]


def _convex_hull(points: list[Point]) -> list[Point]:
    """Counter-clockwise convex hull of at most a few points (Andrew's monotone chain, plain floats)."""
    unique = sorted(set(points))
    if len(unique) <= 2:
        return unique

    def cross(o: Point, a: Point, b: Point) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[Point] = []
    for p in unique:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[Point] = []
    for p in reversed(unique):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def _clip_polygon(polygon: list[Point], width: float, height: float) -> list[Point]:
    """Sutherland-Hodgman clip of a convex polygon to ``[0, width] x [0, height]`` (plain floats)."""
    # Each edge of the rectangle as (axis, bound, keep_greater).
    for axis, bound, greater in ((0, 0.0, True), (0, width, False), (1, 0.0, True), (1, height, False)):
        if not polygon:
            break
        values = [p[axis] - bound for p in polygon]
        inside = [value >= 0 if greater else value <= 0 for value in values]
        out: list[Point] = []
        for i in range(len(polygon)):
            j = (i + 1) % len(polygon)
            if inside[i]:
                out.append(polygon[i])
            if inside[i] != inside[j]:
                t = values[i] / (values[i] - values[j])
                (xi, yi), (xj, yj) = polygon[i], polygon[j]
                out.append((xi + t * (xj - xi), yi + t * (yj - yi)))
        polygon = out
    return polygon


def _clipped_bounds(uv: FloatArray, width: float, height: float) -> FloatArray | None:
    """Bounds ``x1, y1, x2, y2`` of the convex hull of pixels (K, 2) intersected with the image, or None."""
    hull = _convex_hull([(float(u), float(v)) for u, v in uv])
    if len(hull) < 3:
        return None
    polygon = _clip_polygon(hull, width, height)
    if len(polygon) < 3:
        return None
    xs, ys = [p[0] for p in polygon], [p[1] for p in polygon]
    return np.array([min(xs), min(ys), max(xs), max(ys)])


def box_2d_from_corners(
    corners: npt.ArrayLike, intrinsic: npt.ArrayLike, width: float, height: float
) -> FloatArray | None:
    """The 2D box ``[x, y, w, h]`` of one 3D box's camera-frame corners (8, 3), or None.

    The devkit's rule (see the module docstring): convex hull of the projected corners with
    ``z > 0``, intersected with the image, bounded. None when fewer than three corners are in
    front of the camera or the intersection has no area.
    """
    box = project_boxes_2d(np.asarray(corners, dtype=np.float64).reshape(1, 8, 3), intrinsic, width, height)[0]
    return None if np.isnan(box[0]) else box


def project_boxes_2d(corners: npt.ArrayLike, intrinsic: npt.ArrayLike, width: float, height: float) -> FloatArray:
    """2D boxes (M, 4) xywh of M boxes' camera-frame corners (M, 8, 3); NaN rows where not visible.

    All boxes at once: the bounds of the front corners where they all lie inside the image, no box
    where they all lie beyond one side of it (or fewer than three are in front), and otherwise the
    bounds of their convex hull clipped to the image, box by box (a few per frame).
    """
    c = np.asarray(corners, dtype=np.float64).reshape(-1, 8, 3)
    out = np.full((len(c), 4), np.nan)
    if len(c) == 0:
        return out
    k = np.asarray(intrinsic, dtype=np.float64)
    front = c[:, :, 2] > 0
    homogeneous = c @ k.T
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = homogeneous[:, :, :2] / homogeneous[:, :, 2:3]
    enough = front.sum(axis=1) >= 3
    low = np.where(front[..., None], uv, np.inf).min(axis=1)  # (M, 2); +-inf where no corner is in front
    high = np.where(front[..., None], uv, -np.inf).max(axis=1)
    bounds = np.concatenate([low, high], axis=1)
    inside = enough & (bounds[:, 0] >= 0) & (bounds[:, 1] >= 0) & (bounds[:, 2] <= width) & (bounds[:, 3] <= height)
    # every front corner beyond one side: the hull cannot meet the image with any area
    misses = ~enough | (bounds[:, 2] <= 0) | (bounds[:, 3] <= 0) | (bounds[:, 0] >= width) | (bounds[:, 1] >= height)
    bounds[~inside] = np.nan
    straddle = ~inside & ~misses
    for index in np.flatnonzero(straddle):
        clipped = _clipped_bounds(uv[index][front[index]], float(width), float(height))
        if clipped is not None:
            bounds[index] = clipped
    has_area = (bounds[:, 2] - bounds[:, 0] > 0) & (bounds[:, 3] - bounds[:, 1] > 0)
    out[has_area] = np.column_stack([bounds[:, :2], bounds[:, 2:] - bounds[:, :2]])[has_area]
    return out


def in_image_mask(uv: npt.ArrayLike, width: float, height: float, margin: float = 0.0) -> npt.NDArray[np.bool_]:
    """True for pixels strictly inside the image shrunk by ``margin`` (the devkit uses margin 1)."""
    p = np.asarray(uv, dtype=np.float64)
    return (p[:, 0] > margin) & (p[:, 0] < width - margin) & (p[:, 1] > margin) & (p[:, 1] < height - margin)


def points_in_boxes_2d(uv: npt.ArrayLike, boxes: npt.ArrayLike) -> npt.NDArray[np.bool_]:
    """(M, N) mask: pixel n lies in xywh box m (borders included; NaN boxes contain nothing)."""
    p = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    u = p[None, :, 0]
    v = p[None, :, 1]
    with np.errstate(invalid="ignore"):
        return (u >= b[:, 0:1]) & (u <= b[:, 0:1] + b[:, 2:3]) & (v >= b[:, 1:2]) & (v <= b[:, 1:2] + b[:, 3:4])


def lidar_cues(
    points_cam: npt.ArrayLike,
    uv: npt.ArrayLike,
    boxes: npt.ArrayLike,
    min_depth: float = 1.0,
) -> tuple[FloatArray, npt.NDArray[np.int64]]:
    """Median 3D centroid (M, 3; NaN where empty) and count (M,) of the points inside each 2D box.

    ``points_cam`` (N, 3) are camera-frame points and ``uv`` (N, 2) their pixels; only points
    deeper than ``min_depth`` metres count. One mask for all boxes; the medians are per box.
    """
    p = np.asarray(points_cam, dtype=np.float64).reshape(-1, 3)
    pixels = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    keep = p[:, 2] > min_depth
    p = p[keep]
    inside = points_in_boxes_2d(pixels[keep], boxes)
    counts = inside.sum(axis=1)
    centroids = np.full((inside.shape[0], 3), np.nan)
    for index in np.flatnonzero(counts):
        centroids[index] = np.median(p[inside[index]], axis=0)
    return centroids, counts.astype(np.int64)


def lidar_cues_for_boxes(
    points_cam: npt.ArrayLike,
    intrinsic: npt.ArrayLike,
    boxes: npt.ArrayLike,
    min_depth: float = 1.0,
    image_size: tuple[float, float] | None = None,
) -> tuple[FloatArray, npt.NDArray[np.int64]]:
    """:func:`lidar_cues` for any xywh boxes (M, 4) on an image, from camera-frame points (N, 3) alone.

    With ``image_size`` (width, height) only the points whose pixel lies inside the image shrunk by
    :data:`IMAGE_MARGIN` count, as ``map_pointcloud_to_image`` keeps them, so a detection's cue is
    the one ``prepare nuscenes --lidar`` gives the same box.

    The points deeper than ``min_depth`` are projected with the 3x3 ``intrinsic`` first, so a
    caller needs no pixels of its own (a detector's boxes at run time, say). The cue of a box is
    the per-axis median of the points whose pixel falls inside it: points of the frustum behind
    and in front of the object count too, so it is a robust centre of what the box sees, not the
    object's 3D centre.
    """
    p = np.asarray(points_cam, dtype=np.float64).reshape(-1, 3)
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    p = p[p[:, 2] > min_depth]
    uv = project_to_image(p, intrinsic)
    if image_size is not None:
        keep = in_image_mask(uv, image_size[0], image_size[1], margin=IMAGE_MARGIN)
        p, uv = p[keep], uv[keep]
    return lidar_cues(p, uv, b, min_depth)
