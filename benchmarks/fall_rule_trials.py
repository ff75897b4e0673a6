"""Simulation #1, 0° ankle+hhv, single trials: the outcome (ours, paper) of the same run
under the old fall rule (the first sample of the pose condition, or a body contact) and
the current one (:func:`ecmp_viz.sim.metrics.fall`), one JSON line per trial.

    python benchmarks/fall_rule_trials.py 30.555 30.87     (impulses [N·s])

Each impulse runs twice (the ``ours`` run to the sweep's end, the ``paper`` run 1 s
longer), as :func:`push_sweep.trial` does; about 20-40 s each.
"""

import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import numpy as np
import push_sweep as ps

from ecmp_viz.analysis.autopsy import INITIAL_S, base_tilt_deg, fall_rule_mask, fall_verdict
from ecmp_viz.sim import metrics
from ecmp_viz.sim.world import Push


def old_fall(record):
    t = record["time_ns"] * 1e-9
    hits = []
    touched = np.nonzero(np.asarray(record["other_contacts"]) > 0)[0]
    if touched.size:
        hits.append((float(t[touched[0]]), "body_contact"))
    z = record["com"][:, 2]
    first = t <= t[0] + INITIAL_S
    q = record["base_quat_wxyz"]
    low, over = fall_rule_mask(
        z, float(np.median(z[first])), base_tilt_deg(q, np.median(q[first], axis=0))
    )
    for m, why in ((low, "com_height"), (over, "trunk_tilt")):
        if m.any():
            hits.append((float(t[int(np.argmax(m))]), why))
    return min(hits) if hits else (None, None)


def run(imp, paper):
    sim, snap = ps._sim_for("ankle+hhv")
    tm = ps.timing(sim.config)
    peak = imp / (2.0 / math.pi * ps.PUSH_DURATION_S)
    sim.config = replace(sim.config, push=Push(peak, 0.0, ps.PUSH_DURATION_S, tm["push_start_s"]))
    sim.restore(snap)
    fail_dcm = ps.PAPER_FALL_DCM_M if paper else metrics.DIVERGED_DCM_M
    t_end = tm["end_s"] + (ps.PAPER_EXTRA_S if paper else 0.0)

    def stop(rec, k):
        a = rec.a
        return bool(a["other_contacts"][k] > 0) or metrics.diverged(
            a["dcm"][k], a["dcm_desired"][k], fail_dcm
        )

    full = sim.run(t_end - snap["time"], stop=stop)
    return full, tm, t_end


out = {}
for imp in map(float, sys.argv[1:]):
    for paper in (False, True):
        t0 = time.time()
        full, tm, t_end = run(imp, paper)
        res = {}
        for rule in ("old", "new"):
            saved = metrics.fall
            if rule == "old":
                metrics.fall = old_fall
            try:
                if paper:
                    ok = metrics.paper_outcome(full, t_end, ps.PAPER_FALL_DCM_M)
                    f = metrics.fall(full)
                else:
                    o = metrics.push_outcome(
                        full, tm["check_from_s"], tm["end_s"], dcm_tol_m=ps.DCM_TOL_M
                    )
                    ok = o.recovered
                    f = (o.fall_time_s, o.fall_rule)
            finally:
                metrics.fall = saved
            res[rule] = {"recovered": bool(ok), "fall": f}
        v = fall_verdict(
            full["time_ns"] * 1e-9,
            full["com"][:, 2],
            full["base_quat_wxyz"],
            **metrics.support_inputs(full),
        )
        o = metrics.walk_outcome(full, tm["check_from_s"], dcm_tol_m=ps.DCM_TOL_M)
        t = full["time_ns"] * 1e-9
        z = full["com"][:, 2]
        q = full["base_quat_wxyz"]
        tilt = base_tilt_deg(q, np.median(q[t <= t[0] + 0.1], axis=0))
        res["detail"] = {
            "t_end_s": float(t[-1]),
            "other_contacts_any": bool(np.any(full["other_contacts"] > 0)),
            "touched": full.get("touched_bodies"),
            "excused_s": v.excused_s,
            "basis": v.basis,
            "max_tilt_deg": float(tilt.max()),
            "min_com_z": float(z.min()),
            "com_z_end": float(z[-1]),
            "tilt_end_deg": float(tilt[-1]),
            "max_dcm_err": o.max_dcm_error_m,
            "final_dcm_err": o.final_dcm_error_m,
            "slip": o.max_slip_m,
            "wall_s": time.time() - t0,
        }
        key = f"{imp} {'paper' if paper else 'ours'}"
        out[key] = res
        print(key, json.dumps(res, default=str), flush=True)
