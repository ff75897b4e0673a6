"""τ_c commanded vs realised (issue #15.2): the recovery law commands the torque about
the CoM that the whole-body QP can realise with e_cmd (balance_law.RecoveryBalance).

Checked three ways on a short run of experiment #1 (balance-push, 1.3 s: the push
from 0.325 s, the hip/height phase 0.69-1.17 s):
- against the whole-body QP's own realised Σ (f_i × (x − x_i) + τ_i);
- against the physics: MuJoCo's contact wrenches (``tau_c_measured`` less the push's
  own moment about the CoM), which no controller code computes;
- the commanded (f_cmd, τ_c_cmd) pair is contact-feasible: an LP (scipy HiGHS, not
  the controller's daqp) finds contact wrenches inside the contact constraints that
  sum to it.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from scipy.optimize import linprog

from ecmp_viz.control.balance_law import assisting_torque
from ecmp_viz.geometry.constraints import contact_inequalities
from ecmp_viz.sim.runner import Simulation, scenario

HIP = 2  # phase code of hip_height


@functools.lru_cache(maxsize=1)
def _run():
    sim = Simulation(scenario("balance-push"))
    return sim, sim.run(1.3)


def _hip(rec):
    hip = rec["phase"] == HIP
    assert hip.sum() > 100, "the hip/height phase of eq. (74) was not entered"
    return hip


def test_commanded_torque_matches_the_wbc_and_the_physics():
    _sim, rec = _run()
    hip = _hip(rec)
    cmd = rec["tau_c_cmd"][:, :2]
    peak = float(np.max(np.linalg.norm(cmd[hip], axis=1)))
    assert peak > 15.0  # the hip strategy is at work (a torque worth measuring)
    qp = rec["tau_c_realized"][:, :2]
    rms_qp = float(np.sqrt(np.mean(np.sum((cmd[hip] - qp[hip]) ** 2, axis=1))))
    push_moment = np.cross(rec["push_point"] - rec["com"], rec["push_force"])
    phys = (rec["tau_c_measured"] - push_moment)[:, :2]
    err_phys = np.linalg.norm(cmd[hip] - phys[hip], axis=1)
    # MuJoCo's contact solver gives single-tick impulses of ~30 N·m at a CoP on the foot
    # edge (1 % of the ticks); compare the 20 ms centred mean (the analysis' window for
    # extremes, loaders/SCHEMA.md) and the raw median
    box = np.ones(21) / 21.0
    smooth = np.stack([np.convolve(phys[:, i], box, mode="same") for i in range(2)], axis=1)
    rms_phys = float(np.sqrt(np.mean(np.sum((cmd[hip] - smooth[hip]) ** 2, axis=1))))
    # issue #15.2: RMS(τ_c,cmd − τ_c,real) over the hip phase ≤ 25 % of peak |τ_c,cmd|
    assert rms_qp <= 0.25 * peak, (rms_qp, peak)
    assert rms_phys <= 0.25 * peak, (rms_phys, peak)
    assert float(np.median(err_phys)) <= 0.1 * peak, (np.median(err_phys), peak)


@functools.lru_cache(maxsize=1)
def _run_bar():
    """Experiment #4 to past its hip phase (0.55–0.90 s), with MuJoCo's right elbow angle
    read after every physics step (not the controller's state)."""
    sim = Simulation(scenario("multi-contact"))
    adr = sim.m.jnt_qposadr[sim.m.joint("right_elbow").id]
    elbow: list[float] = []
    rec = sim.run(1.2, tick_hook=lambda _r, _k: elbow.append(float(sim.d.qpos[adr])))
    return sim, rec, np.asarray(elbow)


def test_hand_on_the_bar_realises_the_commanded_torque():
    """Exp. #4: with the bar within the arm's reach (the elbow off its 0 rad limit) the
    whole-body QP and the physics realise the law's τ_c (issue #15.2's ≤ 25 %). With
    the paper's point (0.3, −0.6, 1.1) m the elbow was on its limit for 71 % of the hip
    ticks and the gap 43 % (benchmarks/exp4_reach.py)."""
    sim, rec, elbow = _run_bar()
    hip = _hip(rec)
    lo, hi = sim.m.jnt_range[sim.m.joint("right_elbow").id]
    assert np.min(np.minimum(hi - elbow[hip], elbow[hip] - lo)) > 0.05
    cmd = rec["tau_c_cmd"][:, :2]
    peak = float(np.max(np.linalg.norm(cmd[hip], axis=1)))
    assert peak > 15.0
    qp = rec["tau_c_realized"][:, :2]
    rms_qp = float(np.sqrt(np.mean(np.sum((cmd[hip] - qp[hip]) ** 2, axis=1))))
    # the physics: MuJoCo's foot and hand wrenches about the CoM less the push's moment
    push_moment = np.cross(rec["push_point"] - rec["com"], rec["push_force"])
    phys = (rec["tau_c_measured"] - push_moment)[:, :2]
    box = np.ones(21) / 21.0
    smooth = np.stack([np.convolve(phys[:, i], box, mode="same") for i in range(2)], axis=1)
    rms_phys = float(np.sqrt(np.mean(np.sum((cmd[hip] - smooth[hip]) ** 2, axis=1))))
    assert rms_qp <= 0.25 * peak, (rms_qp, peak)
    assert rms_phys <= 0.25 * peak, (rms_phys, peak)


def test_commanded_wrench_is_contact_feasible():
    sim, rec = _run()
    hip = np.flatnonzero(_hip(rec))
    for k in hip[:: max(1, len(hip) // 6)]:
        blocks, rhs, cols_f = [], [], []
        com = rec["com"][k]
        n = 0
        for task in sim.controller.contact_tasks:
            p, R = rec[f"{task.frame}_pos"][k], rec[f"{task.frame}_R"][k]
            c = task.world_contact(p, R)
            A, b = contact_inequalities(c, task.kinds)
            blocks.append((n, A))
            rhs.append(b)
            cols_f.append((n, p, task.dim))
            n += A.shape[1]
        A_ub = np.zeros((sum(a.shape[0] for _, a in blocks), n))
        r0 = 0
        for c0, A in blocks:
            A_ub[r0 : r0 + A.shape[0], c0 : c0 + A.shape[1]] = A
            r0 += A.shape[0]
        # Σ f_i = f_cmd and Σ (f_i × (x − x_i) + τ_i) = τ_c_cmd (eq. 59), soft by slacks s ≥ 0
        A_eq = np.zeros((6, n))
        for c0, p, dim in cols_f:
            r = com - p
            A_eq[0:3, c0 : c0 + 3] = np.eye(3)
            A_eq[3:6, c0 : c0 + 3] = [[0, r[2], -r[1]], [-r[2], 0, r[0]], [r[1], -r[0], 0]]
            if dim == 6:
                A_eq[3:6, c0 + 3 : c0 + 6] = np.eye(3)
        b_eq = np.r_[rec["f_cmd"][k], rec["tau_c_cmd"][k]]
        # variables [w, s+, s-]: minimise Σ slacks
        cost = np.r_[np.zeros(n), np.ones(12)]
        A_eq_s = np.hstack([A_eq, np.eye(6), -np.eye(6)])
        A_ub_s = np.hstack([A_ub, np.zeros((A_ub.shape[0], 12))])
        bounds = [(None, None)] * n + [(0, None)] * 12
        res = linprog(cost, A_ub_s, np.concatenate(rhs), A_eq_s, b_eq, bounds, method="highs")
        assert res.status == 0, res.message
        # infeasible by at most 1 N / 1 N·m in total: the pair is what the feet can do
        assert res.fun < 1.0, (rec["time_ns"][k] * 1e-9, res.fun)


def test_assisting_torque_drops_only_the_opposing_shift():
    # τ_y > 0 shifts the CoP set of a flat foot by +x (eq. 28: −(b²/m)(ẑ × τ)/h_x)
    dxi = np.array([-0.05, 0.0, 0.0])  # DCM error backwards
    tau = np.array([3.0, 40.0, 5.0])  # restoring torque: +x shift opposes, −y shift is orthogonal
    out = assisting_torque(tau, dxi)
    assert out == pytest.approx([3.0, 0.0, 5.0])
    # a torque whose shift points along Δξ is kept as is
    same = assisting_torque(np.array([0.0, -40.0, 0.0]), dxi)
    assert same == pytest.approx([0.0, -40.0, 0.0])
    # an oblique Δξ: the remaining shift (τ_y, −τ_x) is orthogonal to Δξ
    d = np.array([0.03, -0.04, 0.0])
    o = assisting_torque(np.array([-20.0, -10.0, 0.0]), d)
    assert np.dot([o[1], -o[0]], d[:2]) == pytest.approx(0.0, abs=1e-12)
    # no DCM error: unchanged
    assert assisting_torque(tau, np.zeros(3)) == pytest.approx(tau)


def test_bad_gains_raise_a_typed_error():
    from ecmp_viz.control.balance_law import RecoveryBalanceGains
    from ecmp_viz.control.recovery import RecoveryError

    with pytest.raises(RecoveryError, match="ankle_torque"):
        RecoveryBalanceGains(ankle_torque="both")
    with pytest.raises(RecoveryError, match="realise_regularization"):
        RecoveryBalanceGains(realise_regularization=0.0)
