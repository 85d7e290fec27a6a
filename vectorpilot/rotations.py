"""Rotations in the one internal convention: MuJoCo world (x forward/east, y left/north, z up),
quaternions scalar-first (w, x, y, z) rotating body vectors into the world.

Every function takes a single value or a batch (leading dimensions) alike.
"""

from __future__ import annotations

import math

import numpy as np

from vectorpilot.small_vectors import clip


def quat_to_matrix(quat: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions -> (..., 3, 3) rotation matrices R_{B/E} (body to world).

    Element-wise arithmetic only (no BLAS), so a vehicle's matrix is bit-identical whether
    it is computed alone or inside a batch: training and the autopilot see the same numbers.
    """
    q = np.asarray(quat, dtype=np.float64)
    if q.shape == (4,):
        return _one_matrix(*q.tolist())
    matrix = np.empty(q.shape[:-1] + (3, 3))
    for i, row in enumerate(quat_to_rows(q[..., 0], q[..., 1], q[..., 2], q[..., 3])):
        for j, value in enumerate(row):
            matrix[..., i, j] = value
    return matrix


def _one_matrix(w: float, x: float, y: float, z: float) -> np.ndarray:
    """quat_to_matrix of one quaternion in Python floats: the same operations on the same
    doubles (so the same bits), without numpy's per-operation cost on 0-d arrays."""
    return np.array(quat_to_rows(w, x, y, z))


def quat_to_rows(w: float, x: float, y: float, z: float) -> tuple[tuple[float, float, float], ...]:
    """The rows of quat_to_matrix: of one quaternion as Python floats (for per-tick code that
    stays in floats), or of a batch given its component arrays; one formula for both."""
    x2, y2, z2 = x + x, y + y, z + z
    xx, yy, zz = x * x2, y * y2, z * z2
    xy, xz, yz = x * y2, x * z2, y * z2
    wx, wy, wz = w * x2, w * y2, w * z2
    return ((1.0 - (yy + zz), xy - wz, xz + wy),
            (xy + wz, 1.0 - (xx + zz), yz - wx),
            (xz - wy, yz + wx, 1.0 - (xx + yy)))


def matrix_to_euler(rot: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 3) roll, pitch, yaw (Z-Y-X, the paper's psi-theta-phi), radians."""
    r = np.asarray(rot)
    return np.stack(_euler(r[..., 0, 0], r[..., 1, 0], r[..., 2, 0], r[..., 2, 1], r[..., 2, 2], np.arctan2, np.arcsin),
                    axis=-1)


def rows_to_euler(row0, row1, row2) -> tuple[float, float, float]:
    """matrix_to_euler of one matrix given as its rows of Python floats (`quat_to_rows`), for
    per-tick code that stays in floats (telemetry's attitude and headings)."""
    return _euler(row0[0], row1[0], row2[0], row2[1], row2[2], math.atan2, math.asin)


def _euler(r00, r10, r20, r21, r22, atan2, asin):
    """The Z-Y-X angles from the five entries they need; one formula for floats and arrays."""
    return atan2(r21, r22), -asin(clip(r20, -1.0, 1.0)), atan2(r10, r00)


def euler_to_quat(euler: np.ndarray) -> np.ndarray:
    """(..., 3) roll, pitch, yaw (Z-Y-X) -> (..., 4) quaternion (w, x, y, z)."""
    e = np.asarray(euler, dtype=np.float64)
    cr, sr = np.cos(e[..., 0] / 2), np.sin(e[..., 0] / 2)
    cp, sp = np.cos(e[..., 1] / 2), np.sin(e[..., 1] / 2)
    cy, sy = np.cos(e[..., 2] / 2), np.sin(e[..., 2] / 2)
    return np.stack([
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ], axis=-1)


def tilt_cosine(quat: np.ndarray) -> float:
    """Cosine of the angle between body z and world z (1 = level), from a (w, x, y, z) quaternion."""
    _w, x, y, _z = np.asarray(quat, dtype=np.float64).tolist()   # Python floats: a tick's checks call this
    return 1.0 - 2.0 * (x * x + y * y)


def yaw_of(quat: np.ndarray) -> float:
    """Heading of a (w, x, y, z) quaternion: the Z-Y-X yaw, counter-clockwise about world z."""
    w, x, y, z = np.asarray(quat, dtype=np.float64).tolist()
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def yaw_error_rad(quat: np.ndarray, yaw_rad: float) -> float:
    """How far the heading of a (w, x, y, z) quaternion is from `yaw_rad`, in [-pi, pi]."""
    return math.remainder(yaw_of(quat) - yaw_rad, 2.0 * math.pi)


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of (..., 4) quaternions."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape == (4,) == b.shape:   # Python floats: numpy's cost per call is most of the time on 4-vectors
        return np.array(_product(*a.tolist(), *b.tolist()))
    parts = _product(a[..., 0], a[..., 1], a[..., 2], a[..., 3], b[..., 0], b[..., 1], b[..., 2], b[..., 3])
    return np.stack(parts, axis=-1)   # every component mixes a and b: one broadcast shape


def _product(aw, ax, ay, az, bw, bx, by, bz):
    """The Hamilton product's components, of floats or of arrays: one formula, so one
    quaternion and a batch give the same bits."""
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis; numpy.cross costs ten times more on 3-vectors."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape == (3,) == b.shape:   # Python floats, as quat_multiply
        return np.array(_cross(*a.tolist(), *b.tolist()))
    return np.stack(_cross(a[..., 0], a[..., 1], a[..., 2], b[..., 0], b[..., 1], b[..., 2]), axis=-1)


def _cross(a0, a1, a2, b0, b1, b2):
    """The cross product's components, of floats or of arrays (one formula, as `_product`)."""
    return (a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def uniform_quaternion(u: np.ndarray) -> np.ndarray:
    """(..., 3) uniforms in [0, 1) -> (..., 4) quaternions uniform on SO(3) (Shoemake's method)."""
    u = np.asarray(u, dtype=np.float64)
    a, b = np.sqrt(1 - u[..., 0]), np.sqrt(u[..., 0])
    t1, t2 = 2 * np.pi * u[..., 1], 2 * np.pi * u[..., 2]
    return np.stack([b * np.cos(t2), a * np.sin(t1), a * np.cos(t1), b * np.sin(t2)], axis=-1)
