"""Walking building blocks without physics: swing quintics, footstep plans, the WBC frame task."""

from __future__ import annotations

import numpy as np
import pytest

from ecmp_viz.control.gait import WalkConfig, footsteps, phase_at, reference_for
from ecmp_viz.control.planner import DcmReference
from ecmp_viz.control.swing import SwingError, SwingTrajectory, quintic_coefficients
from ecmp_viz.geometry.contacts import SurfaceContact
from ecmp_viz.model.robot import RobotModel
from ecmp_viz.sim.record import LOG_PHASES, log_phase_codes
from ecmp_viz.spatial import GRAVITY_MPS2
from ecmp_viz.wbc.qp import ContactTask, FrameTask, WbcCommand, WbcInputError, WholeBodyController

FEET = {"left": np.array([0.02, 0.09, 0.0]), "right": np.array([0.02, -0.09, 0.0])}


def test_quintic_matches_a_linear_solve():
    rng = np.random.default_rng(3)
    for _ in range(5):
        p0, v0, a0, p1, v1, a1 = rng.normal(size=6)
        T = rng.uniform(0.1, 1.0)
        c = quintic_coefficients(p0, v0, a0, p1, v1, a1, T)[:, 0]
        rows = [
            [1, 0, 0, 0, 0, 0],
            [0, 1, 0, 0, 0, 0],
            [0, 0, 2, 0, 0, 0],
            [1, T, T**2, T**3, T**4, T**5],
            [0, 1, 2 * T, 3 * T**2, 4 * T**3, 5 * T**4],
            [0, 0, 2, 6 * T, 12 * T**2, 20 * T**3],
        ]
        ref = np.linalg.solve(np.array(rows, float), [p0, v0, a0, p1, v1, a1])
        np.testing.assert_allclose(c, ref, rtol=1e-9, atol=1e-9)
    with pytest.raises(SwingError):
        quintic_coefficients(0, 0, 0, 1, 0, 0, 0.0)


def test_swing_apex_ends_and_derivatives():
    sw = SwingTrajectory.plan(1.0, 1.7, [0.02, 0.09, 0.0], [0.2, 0.12, 0.0], 0.06, 0.004)
    p, v, a = sw.sample(1.0)
    np.testing.assert_allclose(p, [0.02, 0.09, 0.0], atol=1e-12)
    assert np.allclose(v, 0) and np.allclose(a, 0)
    p, v, _ = sw.sample(1.7)
    np.testing.assert_allclose(p, [0.2, 0.12, -0.004], atol=1e-12)
    # apex: h above the linear blend at mid-swing (β(½) = ½)
    assert sw.sample(1.35)[0][2] == pytest.approx(0.06 - 0.002, abs=1e-12)
    # finite differences of the position give the velocity and acceleration (independent)
    h = 1e-5
    for t in (1.1, 1.3, 1.55):
        pm, p0, pp = (sw.sample(t + d)[0] for d in (-h, 0.0, h))
        np.testing.assert_allclose((pp - pm) / (2 * h), sw.sample(t)[1], atol=1e-6)
        np.testing.assert_allclose((pp - 2 * p0 + pm) / h**2, sw.sample(t)[2], atol=2e-3)


def test_retarget_is_c2_continuous_and_lands_on_the_new_target():
    sw = SwingTrajectory.plan(0.0, 0.7, [0.0, 0.09, 0.0], [0.0, 0.09, 0.0])
    t = 0.4
    new = sw.retarget(t, [0.25, 0.2])
    for x, y in zip(sw.sample(t), new.sample(t), strict=True):
        np.testing.assert_allclose(x, y, atol=1e-12)
    np.testing.assert_allclose(new.sample(0.7)[0][:2], [0.25, 0.2], atol=1e-12)
    assert sw.retarget(0.69, [1.0, 1.0]) is sw  # too late to move the foot


def _peak_rates(sw, t0, t1, n=400):
    ts = np.linspace(t0, t1, n)
    v = np.array([sw.sample(t)[1][:2] for t in ts])
    a = np.array([sw.sample(t)[2][:2] for t in ts])
    return np.abs(v).max(axis=0), np.abs(a).max(axis=0)


def test_reachable_box_bounds_the_retargeted_quintic():
    """A retarget onto the box's edge peaks at the limit; beyond it the limit is broken;
    a foot already moving fast cannot be turned back within the limits."""
    sw = SwingTrajectory.plan(0.0, 0.7, [0.0, 0.09, 0.0], [0.0, 0.09, 0.0])
    t, vmax, amax = 0.35, 3.0, 40.0
    box = sw.reachable_xy(t, vmax, amax)
    assert box[0, 0] < -0.1 and box[0, 1] > 0.1  # 0.25 s left: ±(a T²/5.77) ≈ ±0.43 m
    for target in ([box[0, 1], 0.09], [box[0, 0], box[1, 1]]):
        v, a = _peak_rates(sw.retarget(t, target), t, sw.t_xy_end_s)
        assert np.all(v <= vmax + 1e-6) and np.all(a <= amax * 1.01), (v, a)
        assert max(v.max() / vmax, a.max() / amax) > 0.97  # the edge is tight
    _, a = _peak_rates(sw.retarget(t, [box[0, 1] + 0.05, 0.09]), t, sw.t_xy_end_s)
    assert a[0] > amax
    # moving fast backwards late in the swing: only targets further back are reachable
    fast = sw.retarget(0.3, [-0.3, 0.09])
    late = fast.reachable_xy(0.55, vmax, amax)
    assert late[0, 1] < -0.1 and late[0, 0] <= late[0, 1]
    # less than 30 ms of horizontal motion left: no retarget, the target stays
    np.testing.assert_allclose(fast.reachable_xy(0.59, vmax, amax)[:, 0], [-0.3, 0.09])


def test_footsteps_alternate_and_advance():
    cfg = WalkConfig("straight", n_steps=4, step_length_m=0.15, t_ss_s=0.9, t_ds_s=0.3)
    steps = footsteps(cfg, FEET)
    assert [s.side for s in steps] == ["right", "left", "right", "left", "right"]
    np.testing.assert_allclose([s.position[0] for s in steps], [0.02, 0.17, 0.32, 0.47, 0.47])
    inplace = footsteps(WalkConfig("in_place", n_steps=3), FEET)
    assert all(np.allclose(s.position, FEET[s.side]) for s in inplace)


def test_reference_starts_at_rest_and_puts_the_ecmp_on_the_stance_foot():
    cfg = WalkConfig("in_place", n_steps=4)
    steps = footsteps(cfg, FEET)
    dz = 0.9
    ref = reference_for(steps, FEET, dz, cfg.t_ss_s, cfg.t_ds_s, cfg.t_hold_s, cfg.t_final_s)
    assert isinstance(ref, DcmReference)
    mid = 0.5 * (FEET["left"] + FEET["right"])
    b = np.sqrt(dz / GRAVITY_MPS2)
    # the initial hold: ξ^d(0) is the standing DCM to within exp(−T_hold/b) of the first shift
    assert np.linalg.norm(ref.dcm(0.0)[:2] - mid[:2]) < 0.09 * np.exp(-cfg.t_hold_s / b)
    assert ref.dcm(0.0)[2] == pytest.approx(dz, abs=1e-9)
    for i in range(3):
        t = cfg.swing_start_s(i) + 0.3
        ph = phase_at(ref, steps, t)
        assert ph.kind == "single" and ph.step == i and ph.stance == steps[i].side
        np.testing.assert_allclose(ref.ecmp(t), steps[i].position, atol=1e-12)
    assert phase_at(ref, steps, cfg.swing_start_s(0) - 0.05).kind == "double"


def test_log_phases_put_hip_height_first_then_the_step_strategy():
    rec = {"phase": np.array([0, 1, 1, 2, 1, 0]), "step_phase": np.array([0, 1, 2, 2, 0, 0])}
    names = [LOG_PHASES[c] for c in log_phase_codes(rec)]
    assert names == [
        "nominal",
        "step_adjusting",
        "step_saturated",
        "hip_height",
        "ankle_saturated",
        "nominal",
    ]


def test_frame_task_drives_the_swing_foot_acceleration():
    robot = RobotModel.toro()
    wbc = WholeBodyController(robot)
    q = robot.standing_configuration()
    v = np.zeros(robot.nv)
    wbc.update(q, v)
    right = ContactTask(
        "right_sole", SurfaceContact("right_sole", np.zeros(3), np.eye(3), 0.095, 0.0475, 0.4)
    )
    a_des = np.array([0.3, 0.0, 1.5, 0.0, 0.0, 0.0])
    f = np.array([0.0, 0.0, robot.mass * GRAVITY_MPS2])
    cmd = WbcCommand(f, np.zeros(3), q, frame_tasks=(FrameTask("left_sole", a_des, 100.0),))
    res = wbc.solve(cmd, [right])
    assert res.ok
    J = robot.frame_jacobian(q, "left_sole")
    achieved = J @ res.a  # v = 0: the bias J̇ v vanishes
    np.testing.assert_allclose(achieved, a_des, atol=0.05 * np.linalg.norm(a_des))
    # without the task the swing foot is not driven that way
    free = wbc.solve(WbcCommand(f, np.zeros(3), q), [right])
    assert np.linalg.norm(J @ free.a - a_des) > 0.5
    with pytest.raises(WbcInputError, match="also a contact"):
        wbc.solve(
            WbcCommand(f, np.zeros(3), q, frame_tasks=(FrameTask("right_sole", a_des),)), [right]
        )
