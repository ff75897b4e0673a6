"""Experiment #4 (hand on the bar): the right elbow against its joint limit and the
commanded-vs-realised τ_c gap (issue #15.2), for the bar's hand point moved.

The elbow angle and its limit are MuJoCo's (``d.qpos`` / ``m.jnt_range`` of joint
``right_elbow``, read after each physics step by a tick hook), not the controller's
state or the analysis. The gap is the test_tau_c_realisable.py measure:
RMS over the hip ticks (phase code 2) of |τ_c,cmd − τ_c,WBC-realised| (x, y) over the
peak |τ_c,cmd| there.

    python benchmarks/exp4_reach.py                      # the current bar point
    python benchmarks/exp4_reach.py --point 0.25,-0.5,1.05 --point 0.3,-0.55,1.1
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this tree's ecmp_viz

from ecmp_viz.model.ik import IkError
from ecmp_viz.sim import scene
from ecmp_viz.sim.metrics import outcome
from ecmp_viz.sim.runner import Simulation, scenario
from ecmp_viz.sim.scene import Push
from ecmp_viz.wbc.qp import Strategies

HIP = 2
AT_LIMIT_RAD = 0.01  # the elbow counts as at its limit within 0.01 rad of it


def measure(
    point: np.ndarray, seconds: float, push: Push | None = None, strategies: str = "all"
) -> dict:
    """One multi-contact run with the hand point ``point`` (the module constant is
    shared by reference by the world, the setup and the controller: set in place)."""
    scene.BAR_CONTACT_POINT[:] = point
    over: dict[str, object] = {"strategies": Strategies.parse(strategies)}
    if push is not None:
        over["push"] = push
    sim = Simulation(scenario("multi-contact", **over))
    m, d = sim.m, sim.d
    j = m.joint("right_elbow").id
    adr, (lo, hi) = m.jnt_qposadr[j], m.jnt_range[j]
    q0 = float(d.qpos[adr])
    elbow: list[float] = []
    rec = sim.run(seconds, tick_hook=lambda _r, _k: elbow.append(float(d.qpos[adr])))
    e = np.asarray(elbow)
    t = rec["time_ns"] * 1e-9
    hip = rec["phase"] == HIP
    at = np.minimum(hi - e, e - lo) < AT_LIMIT_RAD
    cmd, real = rec["tau_c_cmd"][:, :2], rec["tau_c_realized"][:, :2]
    err = np.linalg.norm(cmd - real, axis=1)
    peak = float(np.max(np.linalg.norm(cmd[hip], axis=1))) if hip.any() else float("nan")

    def rms(mask: np.ndarray) -> float | None:
        return float(np.sqrt(np.mean(err[mask] ** 2))) if mask.any() else None

    first = np.flatnonzero(at)
    # phase sequence (run-length) for checking the paper's order
    ph = rec["phase"]
    seq = [int(ph[0])] + [int(p) for a, p in zip(ph[:-1], ph[1:], strict=True) if p != a]
    starts = [float(t[0])] + [float(t[i + 1]) for i in np.flatnonzero(np.diff(ph) != 0)]
    hand = rec.get("right_hand_pos")
    out = outcome(rec)
    return {
        "point_m": [float(x) for x in point],
        "elbow_t0_rad": q0,
        "elbow_limit_rad": [float(lo), float(hi)],
        "elbow_min_max_rad": [float(e.min()), float(e.max())],
        "elbow_first_at_limit_s": float(t[first[0]]) if first.size else None,
        "hip_ticks": int(hip.sum()),
        "hip_at_limit_frac": float(np.mean(at[hip])) if hip.any() else None,
        "peak_cmd_Nm": peak,
        "rms_hip_Nm": rms(hip),
        "rms_hip_frac": (rms(hip) or 0.0) / peak if hip.any() else None,
        "rms_hip_bent_frac": (rms(hip & ~at) or 0.0) / peak if (hip & ~at).any() else None,
        "rms_hip_at_limit_Nm": rms(hip & at),
        "phases": [(s, p) for s, p in zip(starts, seq, strict=True)],
        "strategies": strategies,
        "push": None if push is None else [push.peak_N, push.direction_deg, push.duration_s],
        "recovered": bool(out.recovered),
        "fell": bool(out.fell),
        "max_dcm_error_m": float(out.max_dcm_error_m),
        "max_slip_m": float(out.max_slip_m),
        "settle_time_s": out.settle_time_s,
        "hand_err_max_m": (
            float(np.max(np.linalg.norm(hand - point, axis=1))) if hand is not None else None
        ),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--point", action="append", help="x,y,z of the hand point [m]")
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--push", help="peak_N,direction_deg,duration_s,start_s (default: scenario's)")
    ap.add_argument("--strategies", default="all")
    args = ap.parse_args()
    points = [np.array([float(v) for v in p.split(",")]) for p in args.point or []]
    push = None
    if args.push:
        peak, direction, duration, start = (float(v) for v in args.push.split(","))
        push = Push(peak, direction, duration, start)
    for p in points or [scene.BAR_CONTACT_POINT.copy()]:
        try:
            row = measure(p, args.seconds, push, args.strategies)
        except IkError as e:  # the hand cannot reach the point standing
            row = {"point_m": [float(x) for x in p], "error": str(e)}
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
