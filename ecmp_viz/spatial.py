"""The spatial helpers, one definition each: gravity, [r]×, rotations, quaternions.

Conventions (DESIGN.md): SI units, world frame z up, gravity ``(0, 0, -GRAVITY_MPS2)``.
Quaternions are **w-first, (w, x, y, z)** — viser's and MuJoCo's order — everywhere one
crosses an API here; Foxglove's and scipy's (x, y, z, w) appear only at those edges.
Rotation matrices map a frame's coordinates to the world's: ``R_world_frame``.

Depends on numpy only: the lowest layer, imported by geometry, control, model, sim,
loaders and server alike.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

GRAVITY_MPS2 = 9.81
"""Magnitude g of the gravitational acceleration [m/s²]; the world's gravity is (0, 0, -g)."""


def gravity_vector() -> np.ndarray:
    """The gravitational acceleration (0, 0, -g) [m/s²], shape (3,) (a fresh array)."""
    return np.array([0.0, 0.0, -GRAVITY_MPS2])


def norm(x: ArrayLike) -> float:
    """‖x‖ of a vector: ``float(np.linalg.norm(x))`` bit for bit (its arithmetic, √(x·x)),
    without its Python overhead (a few µs per call on the control tick)."""
    a = x if type(x) is np.ndarray and x.dtype == np.float64 else np.asarray(x, float)
    if a.ndim != 1:
        a = a.ravel()
    return math.sqrt(float(a.dot(a)))


def skew(r: np.ndarray) -> np.ndarray:
    """[r]×, shape (3, 3), with [r]× v = r × v."""
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def rotation_between(a: ArrayLike, b: ArrayLike) -> np.ndarray:
    """The least rotation(s) taking unit vector(s) ``a`` onto ``b``: (..., 3) -> (..., 3, 3).

    Rodrigues with v = a × b, c = a · b: Q = I + [v]× + [v]×² / (1 + c); for c > −1
    (antiparallel vectors have no least rotation; callers keep such frames).
    """
    a_ = np.asarray(a, float)
    b_ = np.asarray(b, float)
    v = np.cross(a_, b_)
    c = np.sum(a_ * b_, axis=-1)
    K = np.zeros((*v.shape[:-1], 3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    return np.eye(3) + K + (K @ K) / (1.0 + np.asarray(c))[..., None, None]


def rotation_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) [rad] (URDF's rpy; DESIGN.md contract 2)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def matrix_from_quat_wxyz(q_wxyz: ArrayLike, normalize: bool = True) -> np.ndarray:
    """Rotation matrix, shape (3, 3), of a quaternion ``(w, x, y, z)``.

    ``normalize=False`` skips dividing by ‖q‖ for a quaternion known to be unit
    (the simulator's state), which keeps those callers' arithmetic unchanged.
    """
    q = np.asarray(q_wxyz, dtype=np.float64)
    # Python floats: the same IEEE double operations as on numpy scalars, less overhead
    w, x, y, z = (q / np.linalg.norm(q) if normalize else q).tolist()
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_wxyz_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` with w >= 0 of a rotation matrix (Shepperd)."""
    R = np.asarray(R, dtype=np.float64)
    t = R[0, 0] + R[1, 1] + R[2, 2]
    if t > 0:
        s = 2.0 * np.sqrt(1.0 + t)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    q_arr = np.array(q)
    q_arr /= np.linalg.norm(q_arr)
    return -q_arr if q_arr[0] < 0 else q_arr


def quat_wxyz_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a ⊗ b of two ``(w, x, y, z)`` quaternions (R(a ⊗ b) = R(a) R(b))."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )
