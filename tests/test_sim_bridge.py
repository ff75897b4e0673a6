"""MuJoCo <-> pinocchio conversions and the contact meter, against MuJoCo's own quantities."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from ecmp_viz.model.robot import RobotModel
from ecmp_viz.sim.bridge import ContactMeter, StateMap
from ecmp_viz.sim.world import WorldConfig, build_world


@pytest.fixture(scope="module")
def setup():
    robot = RobotModel.toro()
    m = build_world(WorldConfig(roller_board=True))  # a second free joint shifts indices
    return robot, m, mujoco.MjData(m), StateMap(m, robot)


def _random(robot, rng):
    lo, hi = robot.model.lowerPositionLimit[7:], robot.model.upperPositionLimit[7:]
    quat = rng.normal(size=4)
    joints = dict(zip(robot.joint_names, rng.uniform(lo, hi), strict=True))
    q = robot.configuration(rng.normal(size=3) + [0, 0, 3], quat, joints)
    return q, rng.normal(size=robot.nv)


def test_round_trip(setup):
    robot, m, d, smap = setup
    rng = np.random.default_rng(10)
    q, v = _random(robot, rng)
    smap.to_mujoco(q, v, d)
    q2, v2 = smap.to_pinocchio(d)
    np.testing.assert_allclose(q2, q, atol=1e-14)
    np.testing.assert_allclose(v2, v, atol=1e-12)
    # MuJoCo stores w first
    np.testing.assert_allclose(d.qpos[3:7], [q[6], q[3], q[4], q[5]], atol=1e-15)


def test_com_velocity_and_momentum_match_mujoco(setup):
    """CoM, CoM velocity, angular momentum about the CoM: MuJoCo subtree values."""
    robot, m, d, smap = setup
    rng = np.random.default_rng(11)
    root = m.body("pelvis").id
    for _ in range(3):
        q, v = _random(robot, rng)
        smap.to_mujoco(q, v, d)
        mujoco.mj_forward(m, d)
        mujoco.mj_subtreeVel(m, d)
        np.testing.assert_allclose(robot.com(q), d.subtree_com[root], atol=1e-10)
        np.testing.assert_allclose(robot.com_velocity(q, v), d.subtree_linvel[root], atol=1e-9)
        h = robot.centroidal_momentum(q, v)
        np.testing.assert_allclose(h[3:], d.subtree_angmom[root], atol=1e-8)


def test_torques_reach_the_named_joint(setup):
    robot, m, d, smap = setup
    for k in (0, 7, 12, 24):
        tau = np.zeros(robot.nv - 6)
        tau[k] = 1.0
        smap.set_torques(tau, d)
        mujoco.mj_fwdActuation(m, d)
        dof = m.jnt_dofadr[m.joint(robot.joint_names[k]).id]
        expected = np.zeros(m.nv)
        expected[dof] = 1.0
        np.testing.assert_allclose(d.qfrc_actuator, expected, atol=1e-15)


def test_contact_meter_against_contact_forces():
    """cfrc_ext route vs. summing mj_contactForce over contacts; total = m g at rest."""
    robot = RobotModel.toro()
    m = build_world(WorldConfig())
    d = mujoco.MjData(m)
    smap = StateMap(m, robot)
    q = robot.standing_configuration()
    q[2] -= 1e-4
    smap.to_mujoco(q, np.zeros(robot.nv), d)
    smap.set_torques(np.zeros(robot.nv - 6), d)
    mujoco.mj_step(m, d)
    meter = ContactMeter(m, {"left_sole": "left_foot", "right_sole": "right_foot"})
    reading = meter.read(d)
    f6 = np.zeros(6)
    for s, body in (("left_sole", "left_foot"), ("right_sole", "right_foot")):
        bid = m.body(body).id
        p = d.site_xpos[m.site(s).id]
        w = np.zeros(6)
        for i in range(d.ncon):
            c = d.contact[i]
            b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
            if bid not in (b1, b2):
                continue
            mujoco.mj_contactForce(m, d, i, f6)
            f = c.frame.reshape(3, 3).T @ f6[:3] * (1.0 if b2 == bid else -1.0)
            w[:3] += f
            w[3:] += np.cross(c.pos - p, f)
        assert d.ncon >= 8
        np.testing.assert_allclose(reading.wrenches[s], w, atol=1e-6)
    total = reading.wrenches["left_sole"][2] + reading.wrenches["right_sole"][2]
    assert total > 0.5 * robot.mass * 9.81  # the impact of 0.1 mm settles within steps
    assert reading.other_contacts == ()
