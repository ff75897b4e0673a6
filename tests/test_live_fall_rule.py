"""The live session's fall flag: the autopsy's fall rule without its "end of the log"
clause (the run goes on). A pose condition with the feet carrying the robot (MuJoCo's
sole wrenches of a standing robot) is no fall; with the end effectors unloaded below
half of m (g + z̈) for PERSIST_S it is one; a body touching the floor is one at once.
"""

from __future__ import annotations

import numpy as np

from ecmp_viz.analysis.autopsy import FALL_COM_FRAC
from ecmp_viz.analysis.events import PERSIST_S
from ecmp_viz.sim.live import LiveSession
from ecmp_viz.sim.record import END_EFFECTORS
from ecmp_viz.spatial import GRAVITY_MPS2

CHUNK_S = 0.02


def _session(monkeypatch, load: dict) -> LiveSession:
    """A standing session whose snapshots see the CoM at 0.6 of its height (the pose
    condition) and the end effectors' f_z scaled by ``load["frac"]`` (the physics runs
    unchanged: only what the fall flag reads is altered)."""
    s = LiveSession("stand")
    run = s.sim.run

    def seen(*a, **k):
        rec = run(*a, **k)
        rec["com"] = rec["com"].copy()
        rec["com"][-1, 2] = (FALL_COM_FRAC - 0.1) * s._com0_z
        for e in END_EFFECTORS:
            w = rec[f"wrench_{e}"].copy()
            w[-1, 2] *= load["frac"]
            rec[f"wrench_{e}"] = w
        rec["other_contacts"] = rec["other_contacts"].copy()
        rec["other_contacts"][-1] = load.get("touch", 0)
        return rec

    monkeypatch.setattr(s.sim, "run", seen)
    return s


def test_live_pose_condition_on_loaded_feet_is_no_fall(monkeypatch):
    load = {"frac": 1.0}
    s = _session(monkeypatch, load)
    for _ in range(10):
        snap = s.advance(CHUNK_S)
    # physics: the soles carry the weight (MuJoCo), the robot stands
    fz = sum(float(s._last[f"wrench_{e}"][-1, 2]) for e in END_EFFECTORS)
    assert abs(fz - s.sim.robot.mass * GRAVITY_MPS2) < 0.05 * s.sim.robot.mass * GRAVITY_MPS2
    assert not snap.fallen


def test_live_unloaded_feet_in_the_pose_condition_is_a_fall_after_persistence(monkeypatch):
    load = {"frac": 1.0}
    s = _session(monkeypatch, load)
    s.advance(CHUNK_S)
    load["frac"] = 0.3  # 0.3 m g on the feet: something else carries the rest
    seen = []
    t0 = None
    for _ in range(4):
        snap = s.advance(CHUNK_S)
        t0 = snap.t_s if t0 is None else t0
        seen.append((snap.t_s - t0, snap.fallen))
    assert all(f is (dt >= PERSIST_S - 1e-9) for dt, f in seen), seen
    assert seen[-1][1]


def test_live_body_contact_is_a_fall_at_once(monkeypatch):
    load = {"frac": 1.0, "touch": 1}
    s = _session(monkeypatch, load)
    assert s.advance(CHUNK_S).fallen
    assert np.isfinite(s.snapshot.com).all()
