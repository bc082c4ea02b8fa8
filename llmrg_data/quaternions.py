"""Quaternions ``w, x, y, z`` in plain numpy, as nuScenes and pyquaternion use them.

R = quaternion_to_matrix([w, x, y, z])        # (3, 3), or (..., 3, 3) for (..., 4)
q = quaternion_multiply(a, b)                 # the Hamilton product a * b
q = quaternion_conjugate(q)                   # the inverse of a unit quaternion
q = quaternion_slerp(q0, q1, amount)          # pyquaternion's Quaternion.slerp, as get_boxes uses it
q = matrix_to_quaternion(R)                   # w >= 0
q = positive_w(q)                             # the sign convention of the prepared files (w >= 0)
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


def quaternion_to_matrix(quaternion: npt.ArrayLike) -> FloatArray:
    """Rotation matrix of a unit quaternion ``w, x, y, z`` (normalised first); works on (..., 4)."""
    q = np.asarray(quaternion, dtype=np.float64)
    if q.shape[-1] != 4:
        raise ValueError(f"expected quaternions of shape (..., 4), got {q.shape}")
    norm = np.sqrt((q * q).sum(axis=-1, keepdims=True))
    if np.any(norm == 0) or not np.all(np.isfinite(norm)):
        raise ValueError("quaternion has zero or non-finite norm")
    q = q / norm
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    matrix = np.empty(q.shape[:-1] + (3, 3))
    matrix[..., 0, 0] = 1 - 2 * (y * y + z * z)
    matrix[..., 0, 1] = 2 * (x * y - w * z)
    matrix[..., 0, 2] = 2 * (x * z + w * y)
    matrix[..., 1, 0] = 2 * (x * y + w * z)
    matrix[..., 1, 1] = 1 - 2 * (x * x + z * z)
    matrix[..., 1, 2] = 2 * (y * z - w * x)
    matrix[..., 2, 0] = 2 * (x * z - w * y)
    matrix[..., 2, 1] = 2 * (y * z + w * x)
    matrix[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return matrix


def quaternion_multiply(a: npt.ArrayLike, b: npt.ArrayLike) -> FloatArray:
    """Hamilton product ``a * b`` of quaternions ``w, x, y, z`` (broadcast over leading axes)."""
    qa = np.asarray(a, dtype=np.float64)
    qb = np.asarray(b, dtype=np.float64)
    aw, ax, ay, az = qa[..., 0], qa[..., 1], qa[..., 2], qa[..., 3]
    bw, bx, by, bz = qb[..., 0], qb[..., 1], qb[..., 2], qb[..., 3]
    out = np.empty(np.broadcast_shapes(qa.shape, qb.shape))
    out[..., 0] = aw * bw - ax * bx - ay * by - az * bz
    out[..., 1] = aw * bx + ax * bw + ay * bz - az * by
    out[..., 2] = aw * by - ax * bz + ay * bw + az * bx
    out[..., 3] = aw * bz + ax * by - ay * bx + az * bw
    return out


def quaternion_conjugate(quaternion: npt.ArrayLike) -> FloatArray:
    """The conjugate ``w, -x, -y, -z`` (the inverse of a unit quaternion)."""
    q = np.array(quaternion, dtype=np.float64)
    q[..., 1:] *= -1.0
    return q


def _fast_normalise(q: FloatArray) -> FloatArray:
    """pyquaternion's ``Quaternion._fast_normalise`` on (..., 4): unchanged within 1e-14 of unit
    length, a Pade step ``(1 + |q|^2) / 2`` within 2.1e-8, else divided by the norm."""
    squared = (q * q).sum(axis=-1, keepdims=True)
    off = np.abs(1.0 - squared)
    with np.errstate(divide="ignore", invalid="ignore"):
        scaled = q / np.where(off < 2.107342e-08, (1.0 + squared) / 2.0, np.sqrt(squared))
    return np.where((off < 1e-14) | (squared == 0), q, scaled)


def quaternion_slerp(q0: npt.ArrayLike, q1: npt.ArrayLike, amount: npt.ArrayLike) -> FloatArray:
    """Spherical interpolation ``w, x, y, z`` from ``q0`` (amount 0) to ``q1`` (amount 1), on (..., 4).

    Step for step pyquaternion's ``Quaternion.slerp``, which the devkit's ``get_boxes`` uses for
    non-key frames: both ends normalised, the shorter arc (``q0`` negated when the dot product is
    negative), a linear blend when the ends are closer than ``dot > 0.9995``.
    """
    a = _fast_normalise(np.asarray(q0, dtype=np.float64))
    b = _fast_normalise(np.asarray(q1, dtype=np.float64))
    amount = np.clip(np.asarray(amount, dtype=np.float64), 0, 1)[..., None]
    dot = (a * b).sum(axis=-1, keepdims=True)
    a = np.where(dot < 0.0, -a, a)
    dot = np.abs(dot)
    linear = _fast_normalise(a + amount * (b - a))
    with np.errstate(divide="ignore", invalid="ignore"):  # the rows blended linearly need no angle
        theta_0 = np.arccos(np.minimum(dot, 1.0))
        sin_theta_0 = np.sin(theta_0)
        theta = theta_0 * amount
        sin_theta = np.sin(theta)
        s0 = np.cos(theta) - dot * sin_theta / sin_theta_0
        s1 = sin_theta / sin_theta_0
        arc = _fast_normalise(s0 * a + s1 * b)
    return np.where(dot > 0.9995, linear, arc)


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


def positive_w(quaternions: npt.ArrayLike) -> FloatArray:
    """The same rotations with the sign chosen so that ``w >= 0`` (q and -q are one rotation)."""
    q = np.array(quaternions, dtype=np.float64)
    return np.where(q[..., :1] < 0, -q, q)
