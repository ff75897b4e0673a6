"""Small rotation helpers (quaternions are w, x, y, z)."""

from __future__ import annotations

import numpy as np

from ecmp_viz.geometry.contacts import tangent_frame
from ecmp_viz.geometry.rotations import matrix_from_quat_wxyz, quat_wxyz_from_matrix

matrix_from_quat = matrix_from_quat_wxyz
quat_from_matrix = quat_wxyz_from_matrix


def frame_from_normal(normal: np.ndarray) -> np.ndarray:
    """R_world_contact = [t1, t2, n] of a point contact (DESIGN.md contract 2)."""
    return tangent_frame(np.asarray(normal, dtype=np.float64))


def normal_from_quat(q_wxyz: np.ndarray) -> np.ndarray:
    """Third column of the rotation matrix (the contact normal of a surface)."""
    w, x, y, z = np.asarray(q_wxyz, dtype=np.float64) / np.linalg.norm(q_wxyz)
    return np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
