"""The TORO-like model: URDF (pinocchio) against MJCF (MuJoCo), and the wrapper by FD.

MuJoCo is imported here only to provide the independent second model
(the package itself imports it only in ecmp_viz.sim).
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from ecmp_viz.model.export import to_mjcf, to_urdf
from ecmp_viz.model.robot import FrameNotFoundError, RobotModel
from ecmp_viz.model.toro import toro_description

ASSETS = Path(__file__).resolve().parents[1] / "assets" / "toro"
REL = 1e-9


@pytest.fixture(scope="module")
def desc():
    return toro_description()


@pytest.fixture(scope="module")
def robot():
    return RobotModel.from_urdf(ASSETS / "toro.urdf")


@pytest.fixture(scope="module")
def mj():
    m = mujoco.MjModel.from_xml_path(str(ASSETS / "toro.xml"))
    return m, mujoco.MjData(m)


def _random_state(robot: RobotModel, rng: np.random.Generator):
    lo = robot.model.lowerPositionLimit[7:]
    hi = robot.model.upperPositionLimit[7:]
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    joints = dict(zip(robot.joint_names, rng.uniform(lo, hi), strict=True))
    q = robot.configuration(rng.normal(size=3), quat, joints)
    v = rng.normal(size=robot.nv)
    return q, v, quat, joints


def _mujoco_state(m, d, p, quat_wxyz, joints):
    d.qpos[:3] = p
    d.qpos[3:7] = quat_wxyz
    for name, value in joints.items():
        d.qpos[m.jnt_qposadr[m.joint(name).id]] = value
    mujoco.mj_forward(m, d)


def _v_pin_to_qvel(robot: RobotModel, m, R_world_base):
    """T (nv_mj, nv_pin) with qvel = T v_pin (SIM-NOTES: free-joint velocity frames)."""
    T = np.zeros((m.nv, robot.nv))
    T[0:3, 0:3] = R_world_base
    T[3:6, 3:6] = np.eye(3)
    for name in robot.joint_names:
        jp = robot.model.joints[robot.model.getJointId(name)].idx_v
        T[m.jnt_dofadr[m.joint(name).id], jp] = 1.0
    return T


def _mujoco_centroidal(m, d):
    """Mass, CoM and A_g (6, nv_mj) from per-body CoM Jacobians, independent of pinocchio."""
    masses = m.body_mass[1:]
    mass = masses.sum()
    com = (masses[:, None] * d.xipos[1:]).sum(0) / mass
    A = np.zeros((6, m.nv))
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    for i in range(1, m.nbody):
        mujoco.mj_jacBodyCom(m, d, jacp, jacr, i)
        R = d.ximat[i].reshape(3, 3)
        I_world = R @ np.diag(m.body_inertia[i]) @ R.T
        r = d.xipos[i] - com
        A[:3] += m.body_mass[i] * jacp
        A[3:] += I_world @ jacr + m.body_mass[i] * np.cross(r, jacp.T).T
    return mass, com, A


def test_published_figures(desc, mj):
    m, d = mj
    assert desc.total_mass == pytest.approx(79.2, rel=1e-12)
    assert len(desc.joints) == 25
    assert m.nu == 25
    # Height: the top of the head sphere above the soles, legs straight.
    mujoco.mj_forward(m, d)
    head = m.geom(m.body("head").geomadr[0])
    top = d.geom_xpos[head.id][2] + head.size[0]
    sole = d.site_xpos[m.site("left_sole").id][2]
    assert top - sole == pytest.approx(1.74, abs=1e-9)
    for side in ("left", "right"):
        g = m.geom(f"{side}_sole_geom")
        assert 2 * g.size[0] == pytest.approx(0.19) and 2 * g.size[1] == pytest.approx(0.095)


def test_urdf_and_mjcf_agree(robot, mj):
    m, d = mj
    rng = np.random.default_rng(0)
    assert robot.mass == pytest.approx(float(m.body_mass.sum()), rel=REL)
    for _ in range(5):
        q, v, quat, joints = _random_state(robot, rng)
        _mujoco_state(m, d, q[:3], quat, joints)
        mass, com, A_mj = _mujoco_centroidal(m, d)
        R = d.xmat[m.body("pelvis").id].reshape(3, 3)
        A_expected = A_mj @ _v_pin_to_qvel(robot, m, R)
        A = robot.centroidal_matrix(q)
        np.testing.assert_allclose(robot.com(q), com, rtol=REL, atol=REL)
        scale = np.abs(A_expected).max()
        np.testing.assert_allclose(A, A_expected, rtol=0, atol=REL * scale)
        # Subtree CoM of MuJoCo, a third computation of the CoM.
        np.testing.assert_allclose(d.subtree_com[1], robot.com(q), atol=REL)


def test_mjcf_in_pinocchio_agrees(robot, desc, tmp_path):
    """pin.buildModelFromMJCF on the MJCF text, joints mapped by name."""
    path = tmp_path / "toro.xml"
    path.write_text(to_mjcf(desc))
    other = RobotModel(pin.buildModelFromMJCF(str(path)))
    assert sorted(other.joint_names) == sorted(robot.joint_names)
    perm = np.zeros((other.nv, robot.nv))  # v_other = perm @ v
    perm[:6, :6] = np.eye(6)
    for name in robot.joint_names:
        i_o = other.model.joints[other.model.getJointId(name)].idx_v
        i_r = robot.model.joints[robot.model.getJointId(name)].idx_v
        perm[i_o, i_r] = 1.0
    rng = np.random.default_rng(1)
    for _ in range(3):
        q, v, quat, joints = _random_state(robot, rng)
        q_o = other.configuration(q[:3], quat, joints)
        np.testing.assert_allclose(other.com(q_o), robot.com(q), rtol=REL, atol=REL)
        A = other.centroidal_matrix(q_o) @ perm
        np.testing.assert_allclose(A, robot.centroidal_matrix(q), atol=REL * np.abs(A).max())


def test_mass_matrix_with_armature_matches_mujoco(mj):
    m, d = mj
    robot = RobotModel.toro()
    rng = np.random.default_rng(2)
    q, v, quat, joints = _random_state(robot, rng)
    _mujoco_state(m, d, q[:3], quat, joints)
    M_mj = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M_mj)
    R = d.xmat[m.body("pelvis").id].reshape(3, 3)
    T = _v_pin_to_qvel(robot, m, R)
    # kinetic energy is frame-independent: v_pinᵀ M_pin v_pin = qvelᵀ M_mj qvel
    np.testing.assert_allclose(robot.mass_matrix(q), T.T @ M_mj @ T, atol=1e-6)


def test_urdf_text_matches_asset(desc):
    assert (ASSETS / "toro.urdf").read_text() == to_urdf(desc)
    assert (ASSETS / "toro.xml").read_text() == to_mjcf(desc)


def test_wrapper_against_finite_differences(robot):
    rng = np.random.default_rng(3)
    model = robot.model
    eps = 1e-6
    q, v, _, _ = _random_state(robot, rng)
    a = rng.normal(size=robot.nv)

    def step(t):
        return pin.integrate(model, q, t * v)

    # CoM velocity = d/dt CoM
    fd = (robot.com(step(eps)) - robot.com(step(-eps))) / (2 * eps)
    np.testing.assert_allclose(robot.com_velocity(q, v), fd, atol=1e-7)
    np.testing.assert_allclose(robot.com_jacobian(q) @ v, fd, atol=1e-7)
    # linear momentum = m * CoM velocity
    h = robot.centroidal_momentum(q, v)
    np.testing.assert_allclose(h[:3], robot.mass * fd, atol=1e-5)
    # h_dot = d/dt h along (q(t), v + t a)
    fd_h = (
        robot.centroidal_momentum(step(eps), v + eps * a)
        - robot.centroidal_momentum(step(-eps), v - eps * a)
    ) / (2 * eps)
    np.testing.assert_allclose(robot.centroidal_momentum_rate(q, v, a), fd_h, atol=1e-5)
    # frame Jacobian: linear part = d/dt position, angular part = rotation rate
    for name in ("left_sole", "right_hand", "imu"):
        J = robot.frame_jacobian(q, name)
        p1, R1 = robot.frame_pose(step(eps), name)
        p0, R0 = robot.frame_pose(step(-eps), name)
        np.testing.assert_allclose(J[:3] @ v, (p1 - p0) / (2 * eps), atol=1e-7)
        omega = pin.log3(R1 @ R0.T) / (2 * eps)
        np.testing.assert_allclose(J[3:] @ v, omega, atol=1e-6)
        np.testing.assert_allclose(robot.frame_velocity(q, v, name), J @ v, atol=1e-10)
        # classical acceleration at a = 0: J_dot v = d/dt (J v) along the path
        fd_jv = (
            robot.frame_jacobian(step(eps), name) @ v - robot.frame_jacobian(step(-eps), name) @ v
        ) / (2 * eps)
        np.testing.assert_allclose(
            robot.frame_acceleration_bias(q, v, name)[:3], fd_jv[:3], atol=1e-5
        )


def test_unknown_frame_lists_valid_names(robot):
    with pytest.raises(FrameNotFoundError) as err:
        robot.frame_pose(robot.standing_configuration(), "left_sool")
    assert "left_sole" in err.value.valid
    assert "left_sole" in str(err.value) and "left_sool" in str(err.value)


def test_standing_configuration_is_level(robot):
    q = robot.standing_configuration()
    for side in ("left", "right"):
        p, R = robot.frame_pose(q, f"{side}_sole")
        assert abs(p[2]) < 1e-12
        np.testing.assert_allclose(R, np.eye(3), atol=1e-12)
    com = robot.com(q)
    assert 0.7 < com[2] < 1.0
