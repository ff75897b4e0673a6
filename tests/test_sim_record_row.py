"""The recorder puts every field where its name says: checked field by field against the
tick record it came from."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ecmp_viz.control.state import SOLES
from ecmp_viz.sim.bridge import measurement
from ecmp_viz.sim.record import _NAN_FIELDS, PHASE_CODES, RECORD_FIELDS, Recorder
from ecmp_viz.sim.runner import scenario
from ecmp_viz.sim.walking import simulation_for
from ecmp_viz.sim.world import Push


def _tick(name: str, **over):
    """A few ticks of a scenario, then one controller tick and its reading, by hand."""
    sim = simulation_for(replace(scenario(name), **over))
    sim.run(0.05)
    m = measurement(sim.smap, sim.d, sim._support(), sim.last_reading)
    _, tick = sim.controller.step(m, sim.d.time)
    return sim, tick, (np.array([1.0, -2.0, 3.0]), np.array([0.1, 0.2, 0.9])), sim.last_reading


def _expected(sim, tick, push, reading) -> dict[str, object]:
    """Each field's value, straight from the objects (what the row must hold)."""
    est, ref, bal, res = tick.estimate, tick.reference, tick.balance, tick.wbc
    q, c = tick.measurement.q, est.centroidal
    out: dict[str, object] = {
        "time_ns": round(tick.t_s * 1e9),
        "base_pos": q[:3],
        "base_quat_wxyz": [q[6], q[3], q[4], q[5]],
        "q": q,
        "v": tick.measurement.v,
        "com": c.com,
        "com_vel": c.com_vel,
        "dcm": c.dcm,
        "dcm_desired": ref.dcm_desired,
        "ecmp_desired": ref.ecmp_desired,
        "e_cmd": bal.e_cmd,
        "e_nom": bal.e_nom,
        "e_ankle_xy": bal.e_ankle_xy,
        "vdot": list(bal.vdot),
        "phase": PHASE_CODES[bal.phase],
        "fallback": int(bal.fallback),
        "e_realized": c.com - (ref.b**2 / sim.robot.mass) * res.f_realized,
        "f_cmd": bal.f_cmd,
        "f_realized": res.f_realized,
        "tau_c_cmd": bal.tau_c_cmd,
        "tau_c_realized": res.tau_c_realized,
        "tau_c_law": [np.nan] * 3 if bal.tau_c_law is None else bal.tau_c_law,
        "e_z_law": bal.e_z_law,
        "l_c": c.l_c,
        "push_force": push[0],
        "push_point": push[1],
        "tau": res.tau,
        "qp_status": res.status,
        "qp_held": res.held_ticks,
        "qp_time_s": res.solve_time_s,
        "other_contacts": len(reading.other_contacts),
        "right_hand_pos": np.zeros(3) if est.right_hand is None else est.right_hand,
        "support_pos": est.support[0],
        "support_R": est.support[1],
    }
    for e in ("left_sole", "right_sole", "right_hand"):
        out[f"wrench_{e}"] = reading.wrenches.get(e, np.zeros(6))
    for s in SOLES:
        p, R = est.soles[s]
        out[f"qp_wrench_{s}"] = res.wrenches.get(s, np.zeros(6))
        out[f"{s}_pos"], out[f"{s}_R"] = p, R
        n0 = sim.setup.sole_init[s][1][:, 2]
        out[f"{s}_tilt"] = np.arccos(np.clip(R[:, 2] @ n0, -1.0, 1.0))
    g = tick.gait
    walk = {
        "in_contact": (1, 1) if g is None else g.in_contact,
        "swing_ref": np.zeros(3) if g is None else g.swing_ref,
        "touchdown_xy": np.zeros(2) if g is None else g.touchdown_xy,
        "swing_t_remaining_s": 0.0 if g is None else g.swing_t_remaining_s,
        "step_phase": 0
        if g is None
        else ("none", "step_adjusting", "step_saturated").index(g.step_phase),
    }
    for f in ("e1", "e2", "pt", "e_ankle", "e1_required"):
        walk[f"step_delta_{f}_xy"] = np.zeros(2) if g is None else getattr(g, f"delta_{f}_xy")
    out.update(walk)
    return out


@pytest.mark.parametrize(
    ("name", "over"),
    [
        ("balance-push", {}),
        ("walk-in-place", {}),
        ("multi-contact", {}),
        ("stand", {"balance_law": "standin", "push": Push(150.0, 90.0, 0.2, 0.0)}),
    ],
)
def test_row_holds_each_field_of_the_tick(name, over):
    sim, tick, push, reading = _tick(name, **over)
    rec = Recorder(3, sim.robot, sim.setup.sole_init)
    rec.put(1, tick, push, reading)
    want = _expected(sim, tick, push, reading)
    assert set(want) == set(RECORD_FIELDS)
    for field in RECORD_FIELDS:
        got = rec.a[field][1]
        np.testing.assert_array_equal(got, np.asarray(want[field]), err_msg=field)
        # the other rows are untouched (zero, or NaN for the "not reported" fields)
        for k in (0, 2):
            other = rec.a[field][k]
            fill = np.isnan(other) if field in _NAN_FIELDS else other == 0
            assert np.all(fill), field
    out = rec.finish(push_on_robot=True)
    for field in RECORD_FIELDS:
        assert out[field].flags.c_contiguous, field
        np.testing.assert_array_equal(out[field], rec.a[field], err_msg=field)
    assert out["q"].dtype == np.float64 and out["time_ns"].dtype == np.int64
