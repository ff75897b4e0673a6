"""Experiments #1 and #4: the phase timeline ①–④ against the paper's narrative (issue #15.2).

The logs are the bundled demo logs (MuJoCo runs of the scenarios, 100 Hz). The paper's
times are its sentences (``ecmp_viz/figures/timeline.py``: EXP1_NARRATIVE,
EXP4_NARRATIVE); the reduced DCM model (SUPPLEMENT's Δξ̇ = (Δξ − Δe)/b + b f/m under
eqs. 63–74) is a second computation of the marks from the physics alone.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ecmp_viz.figures.timeline import (
    EXP1_NARRATIVE,
    EXP1_OPPOSITE_TAU_S,
    EXP4_NARRATIVE,
    EXP4_OPPOSITE_TAU_S,
    MARKS,
    PaperMark,
    TimelineError,
    lip_marks,
    log_marks,
    phase_marks,
    timeline,
    window_deviation,
)

DEMO = Path(__file__).resolve().parents[1] / "assets" / "demo"
TOL_S = 0.3  # issue #15.2: within 0.3 s of the paper's narrative
FRAME_S = 0.01  # the demo logs' 100 Hz
#: reduced model vs MuJoCo: the law's ankle set is not the interval at rest (τ_c of the
#: law shifts it by ~1.5 cm before ②) and the WBC realises e_cmd with a lag
MODEL_TOL_S = 0.08


@pytest.fixture(scope="module")
def logs():
    from ecmp_viz.pipeline.figure_logs import read_log_series

    return {n: read_log_series(DEMO / f"{n}.mcap") for n in ("balance-push", "multi-contact")}


@pytest.fixture(scope="module")
def timelines(logs):
    return {n: timeline(s) for n, s in logs.items()}


@pytest.mark.parametrize(
    ("name", "narrative"), [("balance-push", EXP1_NARRATIVE), ("multi-contact", EXP4_NARRATIVE)]
)
def test_marks_within_0p3_s_of_the_paper(timelines, name, narrative):
    marks = timelines[name].log
    devs = {f"{p.label} {p.relation} {p.t_s}": p.deviation(marks[p.label]) for p in narrative}
    assert all(d is not None and abs(d) <= TOL_S for d in devs.values()), devs


@pytest.mark.parametrize(
    ("name", "t_paper"),
    [("balance-push", EXP1_OPPOSITE_TAU_S), ("multi-contact", EXP4_OPPOSITE_TAU_S)],
)
def test_opposite_torque_within_0p3_s_of_the_paper(timelines, name, t_paper):
    """After the push the posture task takes the angular momentum back: the realised
    τ_c opposes the hip phase's (sec. 6.2 at 1.7 s, sec. 6.5 at 1.7 s)."""
    tl = timelines[name]
    dev = window_deviation(tl.opposite, t_paper)
    assert dev is not None and abs(dev) <= TOL_S, tl.opposite
    assert tl.opposite[0] >= tl.log["③"]


@pytest.mark.parametrize("name", ["balance-push", "multi-contact"])
def test_marks_from_vdot_and_from_phases_agree(timelines, name):
    tl = timelines[name]
    for m in MARKS:
        assert tl.log[m] is not None and tl.phases[m] is not None, (m, tl)
        assert abs(tl.log[m] - tl.phases[m]) <= FRAME_S + 1e-9, (m, tl)
    assert [tl.log[m] for m in MARKS] == sorted(tl.log[m] for m in MARKS)


@pytest.mark.parametrize("name", ["balance-push", "multi-contact"])
def test_reduced_model_predicts_the_simulated_marks(timelines, name):
    """The DCM dynamics with the law and the ankle set's extent at rest, driven by the
    logged push, time ①–④ of the MuJoCo run: the timeline is the physics of the
    paper's gains (k_nom = 4, k_hhv = 1), not an artefact of the simulation."""
    tl = timelines[name]
    for m in MARKS:
        assert tl.lip[m] is not None and abs(tl.lip[m] - tl.log[m]) <= MODEL_TOL_S, (m, tl)


def test_reduced_model_switches_at_the_law_thresholds():
    """Analytic check of the reduced model: eq. (63) leaves the interval at
    |Δξ| = edge/(1 + b k_nom); V̇_ankle = V̇_hhv (eqs. 67, 68) at edge/(1 + b k_hhv)."""
    b, m, edge, dt = 0.31, 79.2, 0.085, 1e-4

    def push(t: float) -> float:
        return 100.0 * np.sin(np.pi * (t - 0.3) / 0.5) if 0.3 <= t <= 0.8 else 0.0

    marks, at = lip_marks(push, b_s=b, mass_kg=m, edge_m=edge, dt_s=dt, t_end_s=3.0)
    assert all(marks[k] is not None for k in MARKS), marks
    step = dt * 0.5  # |Δξ̇| < 0.5 m/s here: the change of Δξ in one step
    assert abs(at["①"] - edge / (1 + b * 4.0)) <= step
    assert abs(at["②"] - edge / (1 + b * 1.0)) <= step
    assert abs(at["③"] - edge / (1 + b * 1.0)) <= step
    assert abs(at["④"] - edge / (1 + b * 4.0)) <= step


def test_exp1_angular_momentum_held_until_4_then_reduced(logs, timelines):
    """Sec. 6.2: "the previously induced angular momentum is only reduced after ④" and
    is being reduced at 1.7 s (the whole-body QP's joint-limit rows keep the hip pitch
    off MuJoCo's limit; without them L_y falls from 7 to 1 N·m·s between ③ and ④)."""
    s, tl = logs["balance-push"], timelines["balance-push"]
    ly = s.l_c[:, 1]
    l3, l4 = ly[s.index_at(tl.log["③"])], ly[s.index_at(tl.log["④"])]
    assert abs(l3) > 3.0  # N·m·s: the hip strategy did generate angular momentum
    assert abs(l4 - l3) <= 0.15 * abs(l3), (l3, l4)
    assert abs(ly[s.index_at(1.7)]) <= 0.5 * abs(l4)


def test_deviation_and_bad_input():
    p = PaperMark("②", 0.8, "≤", "q", "w")
    assert p.deviation(0.7) == 0.0 and p.deviation(0.9) == pytest.approx(0.1)
    assert PaperMark("③", 1.0, "≥", "q", "w").deviation(0.9) == pytest.approx(-0.1)
    assert PaperMark("①", 0.7, "≈", "q", "w").deviation(0.6) == pytest.approx(-0.1)
    assert p.deviation(None) is None
    assert window_deviation((1.2, 1.6), 1.7) == pytest.approx(-0.1)
    assert window_deviation((1.2, 1.6), 1.0) == pytest.approx(0.2)
    assert window_deviation((1.2, 1.6), 1.4) == 0.0
    z = np.zeros((3, 2))
    with pytest.raises(TimelineError, match="lengths"):
        log_marks(np.arange(3.0), z, z, np.zeros(2), np.zeros(3))
    with pytest.raises(TimelineError, match="lengths"):
        phase_marks(np.arange(3.0), ["nominal"] * 2)
    with pytest.raises(TimelineError, match="edge_m"):
        lip_marks(lambda t: 0.0, b_s=0.3, mass_kg=80.0, edge_m=0.0)
    ph = ["nominal", "ankle_saturated", "hip_height", "hip_height", "ankle_saturated", "nominal"]
    assert phase_marks(np.arange(6.0), ph) == {"①": 1.0, "②": 2.0, "③": 4.0, "④": 5.0}
    assert phase_marks(np.arange(2.0), ["nominal", "ankle_saturated"])["②"] is None


def test_which_bodies_can_carry_exp1_angular_momentum():
    """README exp. #1: L_y per unit rate is ≈ 5.6 kg·m² for the trunk turning about the
    hips (legs still) and ≈ 0.05 kg·m² for one hanging arm, so the L_y the hip phase
    builds (−8 N·m·s) is the trunk's. Checked two ways at the rest posture: pinocchio's
    centroidal momentum matrix (what the README quotes) against MuJoCo's angular momentum
    about the CoM (``mj_subtreeVel``'s ``subtree_angmom`` of the robot's root body)."""
    import mujoco
    import pinocchio as pin

    from ecmp_viz.sim.runner import Simulation, scenario

    sim = Simulation(scenario("balance-push"))
    q = sim.setup.q_ref.copy()
    names = sim.robot.joint_names
    root = int(sim.m.jnt_bodyid[0])  # the free joint's body
    assert sim.m.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    A = pin.computeCentroidalMap(sim.robot.model, sim.robot.model.createData(), q)

    def l_y(v: np.ndarray) -> tuple[float, float]:
        sim.smap.to_mujoco(q, v, sim.d)
        mujoco.mj_forward(sim.m, sim.d)
        mujoco.mj_subtreeVel(sim.m, sim.d)
        return float((A @ v)[4]), float(sim.d.subtree_angmom[root][1])

    trunk = np.zeros(sim.robot.nv)
    trunk[4] = -1.0  # the base pitches back at 1 rad/s ...
    for s in ("left", "right"):  # ... the hips extend with it: the thighs keep their pitch
        trunk[6 + names.index(f"{s}_hip_pitch")] = 1.0
    arm = np.zeros(sim.robot.nv)
    arm[6 + names.index("left_shoulder_pitch")] = -1.0  # forward-up
    (pin_t, mj_t), (pin_a, mj_a) = l_y(trunk), l_y(arm)
    assert pin_t == pytest.approx(mj_t, rel=1e-6) and pin_a == pytest.approx(mj_a, rel=1e-6)
    assert -6.5 < pin_t < -5.0, pin_t
    assert abs(pin_a) < 0.1, pin_a
    assert abs(pin_t) > 40 * abs(pin_a)
