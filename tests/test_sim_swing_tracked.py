"""Simulation #1, `ankle+hhv` (k_hhv = 1) pushed sideways (90°, 27.4 N·s, the sweep's set-up):
the swing foot is tracked, not traded off for angular momentum (app. C.6; the
walk-in-place scenario's swing-foot weight). With the old weight (3) the whole-body QP
swung the swing leg under the hip strategy, the foot was ~0.1 m off its trajectory at
the planned touchdown and slid 2 cm on landing (the sweep's first failure at 90°).

Judged from MuJoCo quantities the sweep's criterion does not use: the measured sole
pose against the swing reference, the measured contact forces against the floor's
friction (μ = 0.8), the base tilt and the CoM height. Two runs, ~20 s of CPU.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ecmp_viz.sim.runner import scenario
from ecmp_viz.sim.simulation import Simulation
from ecmp_viz.sim.world import Push
from ecmp_viz.wbc.qp import Strategies

IMPULSE_NS = 27.405
FLOOR_MU = 0.8  # WorldConfig.floor_mu (MuJoCo's floor friction)


def _run(swing_weight: float | None) -> tuple[dict, float]:
    cfg = scenario("walk-in-place")
    w = cfg.walk
    if swing_weight is not None:
        w = replace(w, swing_weight=swing_weight)
    t_push = w.swing_start_s(2) + 0.25
    peak = IMPULSE_NS / (2.0 / np.pi * 0.1)  # half-sine: impulse = 2/π · peak · duration
    cfg = replace(
        cfg,
        strategies=Strategies.parse("hhv"),
        k_hhv=1.0,
        walk=w,
        push=Push(peak, 90.0, 0.1, t_push),
    )
    rec = Simulation(cfg).run(5.6, stop=lambda r, k: bool(r.a["other_contacts"][k] > 0))
    return rec, t_push


def _swing_error_m(rec: dict, t_from: float) -> float:
    """Largest |measured sole − swing reference| over the swings after ``t_from`` [m]."""
    t = rec["time_ns"] * 1e-9
    worst = 0.0
    for col, side in enumerate(("left", "right")):
        m = (rec["in_contact"][:, col] == 0) & (t > t_from)
        if m.any():
            e = np.linalg.norm(rec[f"{side}_sole_pos"][m] - rec["swing_ref"][m], axis=1)
            worst = max(worst, float(e.max()))
    return worst


def test_the_swing_foot_lands_where_planned_and_does_not_slide():
    rec, t_push = _run(None)
    t = rec["time_ns"] * 1e-9
    assert t[-1] >= 5.6 - 2e-3 and not np.any(rec["other_contacts"] > 0)
    # the swing feet follow their trajectories in MuJoCo (< 5 mm)
    assert _swing_error_m(rec, t_push) < 0.005
    # loaded soles stay off the floor's friction limit (measured wrenches; a sliding sole
    # is at |f_xy| / f_z = μ: 0.80 in the run with the old weight, 0.70 at most here)
    for side in ("left_sole", "right_sole"):
        f = rec[f"wrench_{side}"][:, :3]
        loaded = (f[:, 2] > 100.0) & (t > t_push)
        ratio = np.linalg.norm(f[loaded, :2], axis=1) / f[loaded, 2]
        assert ratio.max() < 0.95 * FLOOR_MU, (side, ratio.max())
    # and the robot is upright at its standing height at the end
    x, y = rec["base_quat_wxyz"][-1, 1], rec["base_quat_wxyz"][-1, 2]
    assert np.degrees(np.arccos(1.0 - 2.0 * (x * x + y * y))) < 10.0
    z0 = float(np.median(rec["com"][t < t_push, 2]))
    assert abs(float(rec["com"][-1, 2]) - z0) < 0.03


def test_with_the_old_weight_the_swing_leg_was_traded_for_angular_momentum():
    rec, t_push = _run(3.0)
    assert _swing_error_m(rec, t_push) > 0.03
