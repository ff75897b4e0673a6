"""Quaternion (w, x, y, z) <-> matrix, against scipy's Rotation (x, y, z, w)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ecmp_viz.geometry.rotations import matrix_from_quat_wxyz, quat_wxyz_from_matrix


def test_round_trip_and_scipy_agree_including_the_shepperd_branches():
    rng = np.random.default_rng(0)
    Rs = list(Rotation.random(200, random_state=1))
    # rotations by ~pi about each axis exercise the non-trace branches
    Rs += [Rotation.from_rotvec(np.pi * 0.999 * np.eye(3)[i]) for i in range(3)]
    for r in Rs:
        R = r.as_matrix()
        q = quat_wxyz_from_matrix(R)
        x, y, z, w = r.as_quat()
        ref = np.array([w, x, y, z]) * (1 if w >= 0 else -1)
        np.testing.assert_allclose(q, ref, atol=1e-12)
        np.testing.assert_allclose(matrix_from_quat_wxyz(q * rng.uniform(0.5, 2.0)), R, atol=1e-12)
        assert q[0] >= 0
