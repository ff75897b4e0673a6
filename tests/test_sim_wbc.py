"""Whole-body QP: dynamics consistency (pinocchio ABA), constraints, strategy switches."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from ecmp_viz.geometry.constraints import contact_inequalities
from ecmp_viz.geometry.contacts import SurfaceContact
from ecmp_viz.model.robot import RobotModel
from ecmp_viz.wbc.qp import (
    ContactTask,
    Strategies,
    WbcCommand,
    WbcGains,
    WbcInputError,
    WholeBodyController,
)

HALF_X, HALF_Y = 0.095, 0.0475


@pytest.fixture(scope="module")
def robot():
    return RobotModel.toro()


def _feet(mu=0.4):
    return [
        ContactTask(s, SurfaceContact(s, np.zeros(3), np.eye(3), HALF_X, HALF_Y, mu))
        for s in ("left_sole", "right_sole")
    ]


def _solve(robot, f_cmd, strategies=None, v=None, tau_c=None):
    strategies = Strategies() if strategies is None else strategies
    wbc = WholeBodyController(robot)
    q = robot.standing_configuration()
    v = np.zeros(robot.nv) if v is None else v
    cmd = WbcCommand(np.asarray(f_cmd, float), np.zeros(3) if tau_c is None else tau_c, q)
    res = wbc.step(q, v, cmd, _feet(), strategies)
    assert res.ok
    return wbc, q, v, res


def test_torques_reproduce_the_accelerations(robot):
    """ABA with the QP torques and contact wrenches gives back the QP accelerations."""
    rng = np.random.default_rng(5)
    v = 0.1 * rng.normal(size=robot.nv)
    wbc, q, v, res = _solve(robot, [5.0, -3.0, robot.mass * 9.81], v=v)
    tau_full = np.concatenate([np.zeros(6), res.tau])
    for frame, w in res.wrenches.items():
        J = robot.frame_jacobian(q, frame)
        tau_full += J.T @ w
    a = pin.aba(robot.model, robot.model.createData(), q, v, tau_full)
    np.testing.assert_allclose(a, res.a, atol=1e-6)
    # contact accelerations: J a + J̇ v = −k_d J v
    for frame in res.wrenches:
        J = robot.frame_jacobian(q, frame)
        acc = J @ res.a + robot.frame_acceleration_bias(q, v, frame)
        np.testing.assert_allclose(acc, -wbc.gains.kd_contact * (J @ v), atol=1e-6)


def test_feasible_command_is_realised_within_constraints(robot):
    mg = robot.mass * 9.81
    _, q, _, res = _solve(robot, [20.0, 10.0, mg + 30.0])
    # weighted (soft) priorities: the top task to 0.05 N, the vertical one to 1e-3
    np.testing.assert_allclose(res.f_realized[:2], [20.0, 10.0], atol=0.05)
    assert res.f_realized[2] == pytest.approx(mg + 30.0, rel=1e-3)
    for frame, w in res.wrenches.items():
        p, R = robot.frame_pose(q, frame)
        c = SurfaceContact(frame, p, R, HALF_X, HALF_Y, 0.4)
        A, b = contact_inequalities(c)
        assert np.all(A @ w <= b + 1e-6)
    assert np.all(np.abs(res.tau) <= robot.model.effortLimit[6:] + 1e-9)


def test_strategies_decide_what_gives_way(robot):
    """A horizontal force the feet alone cannot deliver (eCMP ~0.25 m behind the CoM)."""
    mg = robot.mass * 9.81
    com_z = robot.com(robot.standing_configuration())[2]
    f_x = mg * 0.25 / com_z  # eCMP far outside the feet (CoP box ±0.095 m)
    f_cmd = np.array([f_x, 0.0, mg])
    _, _, _, hip = _solve(robot, f_cmd, Strategies(hip=True, height=False))
    _, _, _, none = _solve(robot, f_cmd, Strategies(hip=False, height=False))
    _, _, _, height = _solve(robot, f_cmd, Strategies(hip=False, height=True))
    # hip: horizontal force realised, paid for with a torque about the CoM
    assert hip.f_realized[0] == pytest.approx(f_x, rel=5e-3)  # weighted, not strict
    assert abs(hip.tau_c_realized[1]) > 50.0
    # ankle only (hip and height off): the paper's ankle variant only sets Δe_hhv of
    # eq. (70) to zero (sec. 6.1) and keeps the whole-body weights; the recovery law
    # never commands an eCMP outside the ankle set. So an infeasible command is traded
    # off exactly as with both strategies on (no reordering of the tasks)
    _, _, _, both = _solve(robot, f_cmd, Strategies(hip=True, height=True))
    np.testing.assert_allclose(none.f_realized, both.f_realized, atol=1e-6)
    np.testing.assert_allclose(none.tau_c_realized, both.tau_c_realized, atol=1e-6)
    # hip only keeps the vertical force (strict), height only keeps the torque (strict)
    assert abs(hip.f_realized[2] - mg) < 1.0
    assert abs(height.tau_c_realized[1]) < 1.0
    # height only: more vertical force buys more horizontal force (CoP ratio)
    assert height.f_realized[2] > mg + 20.0
    assert height.f_realized[0] > 0.9 * f_x  # 197 of 207 N (ankle alone, strict: 82 N)


def test_joint_limits_brake_a_joint_before_its_limit(robot):
    """A knee 3° from straight, straightening at 2 rad/s: the QP brakes it so that it would
    not pass q_min + margin within the horizon T (it coasts through without the rows)."""
    q = robot.standing_configuration()
    i = robot.joint_names.index("left_knee")
    q_min = robot.model.lowerPositionLimit[7 + i]
    q[7 + i] = q_min + np.radians(3.0)
    v = np.zeros(robot.nv)
    v[6 + i] = -2.0
    cmd = WbcCommand(np.array([0.0, 0.0, robot.mass * 9.81]), np.zeros(3), q)
    g = WbcGains(joint_limit_horizon_s=0.1)
    res = WholeBodyController(robot, g).step(q, v, cmd, _feet())
    free = WholeBodyController(robot).step(q, v, cmd, _feet())  # default: no rows
    assert res.ok and free.ok
    T, m = g.joint_limit_horizon_s, g.joint_limit_margin_rad
    bound = 2.0 * (q_min + m - q[7 + i] - v[6 + i] * T) / T**2
    assert bound > 0.0  # must brake
    assert res.a[6 + i] >= bound - 1e-6
    assert free.a[6 + i] < bound - 1.0


def test_bad_inputs_raise_typed_errors(robot):
    wbc = WholeBodyController(robot)
    q = robot.standing_configuration()
    with pytest.raises(WbcInputError):
        wbc.step(q, np.zeros(robot.nv), WbcCommand(np.zeros(3), np.zeros(3), q), [])
    with pytest.raises(WbcInputError):
        Strategies.parse("ankle,backflip")
    assert Strategies.parse("hhv") == Strategies(True, True)
    assert Strategies.parse("ankle") == Strategies(False, False)
    with pytest.raises(WbcInputError):
        ContactTask("left_sole", SurfaceContact("l", np.ones(3), np.eye(3), 0.1, 0.05, 0.4))


def test_controller_packages_do_not_import_mujoco():
    code = (
        "import sys, ecmp_viz.wbc, ecmp_viz.model, ecmp_viz.model.ik;"
        "assert 'mujoco' not in sys.modules, 'mujoco imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
