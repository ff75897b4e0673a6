"""The spatial helpers (ecmp_viz.spatial) against scipy's Rotation (x, y, z, w) and numpy."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ecmp_viz.spatial import (
    GRAVITY_MPS2,
    gravity_vector,
    matrix_from_quat_wxyz,
    quat_wxyz_from_matrix,
    quat_wxyz_multiply,
    rotation_between,
    rotation_from_rpy,
    skew,
)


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


def test_skew_is_the_cross_product():
    rng = np.random.default_rng(2)
    for _ in range(50):
        r, v = rng.normal(size=3), rng.normal(size=3)
        np.testing.assert_allclose(skew(r) @ v, np.cross(r, v), atol=1e-14)
        np.testing.assert_array_equal(skew(r), -skew(r).T)


def test_rpy_matches_scipy_extrinsic_xyz():
    """URDF rpy: fixed axes x, then y, then z = scipy's extrinsic "xyz"."""
    rng = np.random.default_rng(3)
    for _ in range(50):
        rpy = rng.uniform(-np.pi, np.pi, 3)
        ref = Rotation.from_euler("xyz", rpy).as_matrix()
        np.testing.assert_allclose(rotation_from_rpy(*rpy), ref, atol=1e-13)


def test_quaternion_product_composes_rotations_and_matches_scipy():
    for a, b in zip(Rotation.random(50, random_state=4), Rotation.random(50, random_state=5)):
        qa = np.roll(a.as_quat(), 1)  # scipy (x, y, z, w) -> (w, x, y, z)
        qb = np.roll(b.as_quat(), 1)
        q = quat_wxyz_multiply(qa, qb)
        ref = np.roll((a * b).as_quat(), 1)
        np.testing.assert_allclose(q * np.sign(q[0]), ref * np.sign(ref[0]), atol=1e-13)
        np.testing.assert_allclose(
            matrix_from_quat_wxyz(q), matrix_from_quat_wxyz(qa) @ matrix_from_quat_wxyz(qb),
            atol=1e-13,
        )  # fmt: skip


def test_unnormalised_path_is_the_same_formula_for_unit_quaternions():
    for r in Rotation.random(20, random_state=6):
        q = np.roll(r.as_quat(), 1)
        np.testing.assert_allclose(
            matrix_from_quat_wxyz(q, normalize=False), r.as_matrix(), atol=1e-13
        )
    # a non-unit quaternion is not normalised on that path: the matrix scales
    assert not np.allclose(matrix_from_quat_wxyz(2 * q, normalize=False), r.as_matrix())


def test_gravity_has_one_value_and_points_down():
    assert GRAVITY_MPS2 == 9.81  # DESIGN.md conventions
    g = gravity_vector()
    np.testing.assert_array_equal(g, [0.0, 0.0, -9.81])
    g[2] = 0.0  # a fresh array each call: no shared mutable state
    assert gravity_vector()[2] == -9.81


def test_rotation_between_is_the_least_rotation_of_scipy():
    """Q a = b, Q a proper rotation, its angle arccos(a·b) about a × b: the axis-angle
    rotation built by scipy, for a batch and for one pair (tolerance 1e-12)."""
    rng = np.random.default_rng(7)
    a = rng.normal(size=(200, 3))
    b = rng.normal(size=(200, 3))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    keep = np.sum(a * b, axis=1) > -0.99  # away from the antiparallel singularity
    a, b = a[keep], b[keep]
    Q = rotation_between(a, b)
    axis = np.cross(a, b)
    angle = np.arctan2(np.linalg.norm(axis, axis=1), np.sum(a * b, axis=1))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    ref = Rotation.from_rotvec(axis * angle[:, None]).as_matrix()
    np.testing.assert_allclose(Q, ref, atol=1e-12)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", Q, a), b, atol=1e-12)
    np.testing.assert_allclose(rotation_between(a[0], b[0]), ref[0], atol=1e-12)
    np.testing.assert_allclose(rotation_between(a[0], a[0]), np.eye(3), atol=1e-15)
