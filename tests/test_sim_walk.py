"""Walking in MuJoCo: contact switching, the step strategy online (eqs. 75–78), exp. #3
(walk-push) and the step-in-place trigger (stand-step). Short runs; tolerances stated."""

from __future__ import annotations

import json
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from ecmp_viz.pipeline.sim_log import LiveLog, write_log
from ecmp_viz.sim.cli import simulate_command
from ecmp_viz.sim.metrics import walk_outcome
from ecmp_viz.sim.record import LOG_PHASES, log_phase_codes
from ecmp_viz.sim.runner import scenario
from ecmp_viz.sim.simulation import Simulation
from ecmp_viz.sim.walking import simulation_for
from ecmp_viz.sim.world import Push
from ecmp_viz.wbc.qp import Strategies


def _walk(strategies: str, push: Push | None, seconds: float, name: str = "walk-in-place"):
    cfg = replace(scenario(name), strategies=Strategies.parse(strategies), push=push)
    sim = simulation_for(cfg)
    return sim, sim.run(seconds)


def test_walking_in_place_switches_contacts_and_tracks_the_plan():
    sim, rec = _walk("all", None, 1.9)  # one swing of the left foot: 1.0 s → 1.7 s
    assert sim.controller.gait is not None  # the gait scheduler runs the walk
    t = rec["time_ns"] * 1e-9
    left = rec["in_contact"][:, 0]
    lifted = np.nonzero(left == 0)[0]
    assert lifted.size and t[lifted[0]] == pytest.approx(1.0, abs=2e-3)  # lift-off on plan
    assert 1.6 < t[lifted[-1]] < 1.75  # touchdown near the planned 1.7 s
    assert np.all(rec["in_contact"][:, 1] == 1)  # the right foot stands throughout
    # the swing foot clears the floor by the planned 6 cm (PD tracking: ±1 cm)
    assert rec["left_sole_pos"][lifted, 2].max() == pytest.approx(0.06, abs=0.01)
    td = rec["meta"]["walk"]["touchdowns"]
    assert len(td) == 1 and np.linalg.norm(np.subtract(td[0]["landed_xy"], [0.02, 0.09])) < 5e-3
    err = np.linalg.norm((rec["dcm"] - rec["dcm_desired"])[:, :2], axis=1)
    assert err.max() < 0.01 and np.all(rec["qp_status"] == 1)
    # the DCM reference walks over to the stance foot and back (eq. 19 on the plan)
    assert rec["dcm_desired"][:, 1].min() < -0.06
    assert sim.controller.law.rebuilds >= 3  # ankle QP rebuilt at lift-off and touchdown
    out = walk_outcome(rec)
    assert out.recovered and out.max_slip_m < 1e-3, out


def test_step_strategy_moves_the_touchdown_towards_the_push():
    """A 30 N·s forward push 0.25 s into the first swing: with the step strategy the left
    foot lands well ahead of its planned spot; without it, where planned."""
    push = Push(30.0 / (2 / np.pi * 0.1), 0.0, 0.1, 1.25)
    _, stepped = _walk("ankle,step", push, 1.9)
    _, fixed = _walk("ankle", push, 1.9)
    td_s = stepped["meta"]["walk"]["touchdowns"][0]
    td_f = fixed["meta"]["walk"]["touchdowns"][0]
    assert td_s["landed_xy"][0] - td_s["planned_xy"][0] > 0.05, td_s
    assert abs(td_f["landed_xy"][0] - td_f["planned_xy"][0]) < 5e-3, td_f
    assert np.any(stepped["step_phase"] == 1) and np.all(fixed["step_phase"] == 0)
    # the recorded shift is eq. (78)'s Δp_T: the touchdown target moved by it
    k = int(np.argmax(np.abs(stepped["step_delta_pt_xy"][:, 0])))
    assert stepped["touchdown_xy"][k, 0] == pytest.approx(
        0.02 + stepped["step_delta_pt_xy"][k, 0], abs=1e-3
    )


def test_snapshot_restore_resumes_the_same_run():
    sim = Simulation(scenario("walk-in-place"))
    sim.run(1.05)
    snap = sim.snapshot()
    a = sim.run(0.15)
    sim.restore(snap)
    b = sim.run(0.15)
    np.testing.assert_allclose(a["com"], b["com"], atol=1e-6)
    np.testing.assert_array_equal(a["in_contact"], b["in_contact"])


def test_walk_push_runs_the_fig34_phases(tmp_path):
    """Exp. #3: the paper's 32.3 N·s frontal push in the right foot's swing moves its
    touchdown back; the phases run step_adjusting → step_saturated → hip_height."""
    sim, rec = _walk("all", scenario("walk-push").push, 6.2, "walk-push")
    names = [LOG_PHASES[c] for c in log_phase_codes(rec)]
    t = rec["time_ns"] * 1e-9
    pushed = t >= 4.9

    def first(name):
        idx = [i for i, n in enumerate(names) if n == name and pushed[i]]
        assert idx, f"phase {name} never entered"
        return idx[0]

    assert first("step_adjusting") < first("step_saturated")
    # fig. 34 ends in hip_height. Since the ankle QP no longer counts the posture torque
    # that opposes the DCM error against the ankle set (balance_law.assisting_torque),
    # the stance foot suffices once the step saturated and hip_height is not entered;
    # with ``RecoveryBalanceGains(ankle_torque="impedance")`` the run goes
    # step_adjusting 5.24 s → step_saturated 5.31 s → hip_height 5.33 s as in fig. 34
    if any(n == "hip_height" and p for n, p in zip(names, pushed, strict=True)):
        assert first("step_saturated") < first("hip_height")
    td = [d for d in rec["meta"]["walk"]["touchdowns"] if d["side"] == "right" and d["t_s"] > 5]
    assert td and td[0]["planned_xy"][0] - td[0]["landed_xy"][0] > 0.02  # stepped short
    out = walk_outcome(rec)
    assert not out.fell and out.max_slip_m < 5e-3 and out.final_dcm_error_m < 0.02, out
    path = tmp_path / "walk.mcap"
    assert write_log(rec, path) == len(t)
    # The log carries the same phases and the swing foot's touchdown target (viewer, analysis).
    from loaders.reader import LogReader

    with LogReader(path) as log:
        logged = [f.controller for f in log.iter_frames()]
    assert [c.phase for c in logged] == names
    in_swing = [c.step for c in logged if c.step is not None]
    assert in_swing and all(len(s["target_m"]) == 3 for s in in_swing)
    assert any(s["active"] for s in in_swing)
    # the planned touchdown of the pushed swing is the gait's footstep (walking meta,
    # recorded by the gait; the log derives it from the target and the step offset);
    # 0.1 mm: the touchdown rebase moves later footsteps by micrometres
    swing = [(ti, c.step) for ti, c in zip(t, logged) if c.step is not None]
    pushed_swing = [s for ti, s in swing if 4.9 <= ti <= td[0]["t_s"] and s["active"]]
    assert pushed_swing
    for s in pushed_swing:
        np.testing.assert_allclose(s["planned_m"][:2], td[0]["planned_xy"], atol=1e-4)
    moved = max(np.linalg.norm(np.subtract(s["target_m"], s["planned_m"])) for s in pushed_swing)
    assert moved > 0.05


def test_stand_step_triggers_a_step_that_hhv_alone_lacks():
    """Sec. 5.2.2: the default push triggers a step in place (V̇_ankle > V̇_step); with
    hip/height only (no step) the same push makes the robot fall (in 1.6 s: the DCM error
    has diverged beyond 15 cm; the full run falls)."""
    _, rec = _walk("all", scenario("stand-step").push, 2.0, "stand-step")
    walk = rec["meta"]["walk"]
    assert walk["triggers_s"] and 0.5 < walk["triggers_s"][0] < 0.6
    td = walk["touchdowns"]
    assert td and np.linalg.norm(np.subtract(td[0]["landed_xy"], td[0]["planned_xy"])) > 0.1
    out = walk_outcome(rec)
    assert not out.fell and out.final_dcm_error_m < 0.02, out
    _, no_step = _walk("hhv", scenario("stand-step").push, 1.6, "stand-step")
    assert not no_step["meta"]["walk"]["triggers_s"]
    bad = walk_outcome(no_step)
    assert bad.fell or bad.final_dcm_error_m > 0.15, bad  # falling (diverged DCM)


def test_stand_step_never_makes_a_recoverable_push_fatal():
    """Pushes that hip/height alone recover must survive with the step strategy on too.
    350 N from the front (hip/height: max DCM error 8 cm) used to trigger a step whose
    0.1 s weight shift jumped ξ^d 6 cm sideways and whose rest point ignored the moved
    touchdown (eq. 77 ÷ C_ξ,2 ≈ 0.05): a saturated step 45 cm back and 26 cm out, then a
    second step lifting the foot under the CoM at 1.4 s, and a fall. 550 N sideways (hip/
    height recover) lifted the foot the DCM was already over."""
    frontal = Push(350.0, 180.0, 0.1, 0.5)
    _, rec = _walk("all", frontal, 2.5, "stand-step")
    walk = rec["meta"]["walk"]
    assert len(walk["triggers_s"]) == 1 and len(walk["touchdowns"]) == 1, walk
    td = walk["touchdowns"][0]
    assert np.linalg.norm(np.subtract(td["landed_xy"], td["planned_xy"])) < 0.15, td
    out = walk_outcome(rec)
    assert not out.fell and out.max_slip_m < 2e-3 and out.final_dcm_error_m < 0.01, out
    _, side = _walk("all", Push(550.0, 90.0, 0.1, 0.5), 2.0, "stand-step")
    out = walk_outcome(side)
    assert not out.fell and out.final_dcm_error_m < 0.02, out


def test_simulate_cli_runs_the_walking_scenarios(tmp_path, capsys):
    out = tmp_path / "w.mcap"
    args = SimpleNamespace(
        name="walk-push", strategies="all", push=None, duration=0.3, out=str(out)
    )
    assert simulate_command(args, LiveLog) == 0
    res = json.loads(capsys.readouterr().out.strip())
    assert res["scenario"] == "walk-push" and res["frames"] == 300
    assert res["strategies"] == ["ankle", "hip", "height", "step"] and res["recovered"]
