"""Experiments #1 and #4: the phase timeline ①–④ against the paper's narrative (issue #15.2).

For each log (default: the bundled demo logs of exp. #1 and #4) it prints ①–④ read
three ways — from the logged eCMPs and V̇ by the paper's definitions, from the logged
strategy phases, and predicted by the reduced DCM model driven by the logged push
(``ecmp_viz/figures/timeline.py``) — next to the paper's times, each with the sentence
it comes from, and the difference (0 where the paper gives a bound that holds).

``--study`` runs exp. #1 (2.6 s each, all strategies) under the two readings of the
paper's "a maximum force of 102.7 N and an impulse of 33.4 Ns at t = 0.58 s" (the
push starting at 0.58 s / peaking there; before: 0.5 s from 0.6 s), with and without
the whole-body QP's joint-limit rows, with the catalogue's 90 % CoP box, and the
paper's push with TORO's whole foot as the CoP set, and with the law's ankle set on the
90 % box but the whole-body QP on the foot (a variant of this study only). It prints the
same marks, the longest time a joint spends on MuJoCo's limit (``m.jnt_range``,
``d.qpos`` of the record), the realised RMS of (τ_c,y measured, 20 ms mean) −
τ_c,y,cmd between ③ and ④, the CoM's lowest height (the sag after ④ with the 90 %
box), the lowest L_y, the trunk's lowest pitch, the largest |shoulder pitch|, the
soles' largest tilt and how long V̇_ankle > 0; then the ankle-only outcome per CoP set.

    python benchmarks/phase_timeline.py [--exp1 LOG] [--exp4 LOG] [--json OUT]
    python benchmarks/phase_timeline.py --study
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this tree's ecmp_viz

from ecmp_viz.figures.timeline import (  # noqa: E402
    EXP1_NARRATIVE,
    EXP1_OPPOSITE_TAU_S,
    EXP4_NARRATIVE,
    EXP4_OPPOSITE_TAU_S,
    MARKS,
    PaperMark,
    lip_marks,
    log_marks,
    timeline,
    window_deviation,
)
from ecmp_viz.pipeline.figure_logs import read_log_series  # noqa: E402

DEMO = Path(__file__).resolve().parents[1] / "assets" / "demo"
TOL_S = 0.3  # issue #15.2: within 0.3 s of the paper's narrative


def _f(t: float | None) -> str:
    return "—" if t is None else f"{t:.2f}"


def compare(marks: dict[str, float | None], narrative: tuple[PaperMark, ...]) -> list[dict]:
    """Per paper time: ours, the difference [s] and whether it is within TOL_S."""
    rows = []
    for p in narrative:
        ours = marks.get(p.label)
        dev = p.deviation(ours)
        rows.append(
            {
                "mark": p.label,
                "ours_s": ours,
                "paper": f"{p.relation} {p.t_s:.1f} s",
                "diff_s": dev,
                "within_tol": dev is not None and abs(dev) <= TOL_S,
                "quote": p.quote,
                "where": p.where,
            }
        )
    return rows


def report(name: str, path: Path, narrative: tuple[PaperMark, ...]) -> dict:
    """Read one log, print its timeline against the paper's; returns it as JSON."""
    s = read_log_series(path)
    tl = timeline(s)
    print(f"\n{name}: {path.name} (edge of the ankle set along the push {tl.edge_m * 100:.1f} cm)")
    print("  mark  log(V̇/eCMP)  phases  reduced model")
    for m in MARKS:
        print(f"  {m}     {_f(tl.log[m]):>6}     {_f(tl.phases[m]):>6}   {_f(tl.lip[m]):>6}")
    rows = compare(tl.log, narrative)
    print("  mark  ours   paper     diff   within 0.3 s   (the paper's sentence)")
    for r in rows:
        d = "—" if r["diff_s"] is None else f"{r['diff_s']:+.2f}"
        print(
            f"  {r['mark']}     {_f(r['ours_s']):>5}  {r['paper']:<8}  {d:>5}  {r['within_tol']!s:<5}"
        )
        print(f"        “{r['quote']}” ({r['where']})")
    if tl.later:
        runs = ", ".join(f"{r['phase']} {r['t_start']:.2f}–{r['t_end']:.2f} s" for r in tl.later)
        print(f"  after ④: {runs}")
    out = {"log": str(path), "edge_m": tl.edge_m, "log_marks": tl.log, "phase_marks": tl.phases}
    out |= {"lip_marks": tl.lip, "paper": rows, "later": tl.later}
    t_opp = EXP4_OPPOSITE_TAU_S if narrative is EXP4_NARRATIVE else EXP1_OPPOSITE_TAU_S
    dev = window_deviation(tl.opposite, t_opp)
    w = "none" if tl.opposite is None else f"{tl.opposite[0]:.2f}–{tl.opposite[1]:.2f} s"
    d = "—" if dev is None else f"{dev:+.2f}"
    print(
        f"  realised τ_c opposite to the hip phase's (the posture task): {w}; the paper: "
        f"at {t_opp} s (diff {d} s)"
    )
    out["opposite_tau_window_s"], out["opposite_tau_diff_s"] = tl.opposite, dev
    return out


def _record_marks(rec: dict) -> dict[str, float | None]:
    t = rec["time_ns"] * 1e-9
    return log_marks(
        t, rec["e_nom"][:, :2], rec["e_ankle_xy"], rec["vdot"][:, 1], rec["vdot"][:, 2]
    )


def _limit_run_s(rec: dict, sim, tol_rad: float = 0.005) -> tuple[float, str]:
    """The longest time one joint spends within ``tol_rad`` of MuJoCo's range
    (``m.jnt_range``, ``d.qpos`` of the record) [s], and that joint."""
    best, name = 0, ""
    for j, n in enumerate(sim.robot.joint_names):
        lo, hi = sim.m.jnt_range[sim.m.joint(n).id]
        qj = rec["q"][:, 7 + j]
        on = np.concatenate(([0], ((qj > hi - tol_rad) | (qj < lo + tol_rad)).astype(int), [0]))
        d = np.flatnonzero(np.diff(on))
        run = int(np.max(d[1::2] - d[::2])) if len(d) else 0
        if run > best:
            best, name = run, n
    return best * float(sim.m.opt.timestep), name


def _trunk_pitch(quat_wxyz: np.ndarray) -> np.ndarray:
    """Pitch of the base (rotation about y of a z-y-x Euler decomposition) [rad]."""
    w, x, y, z = quat_wxyz.T
    return np.arcsin(np.clip(2.0 * (w * y - x * z), -1.0, 1.0))


def _split_law(cfg, law_scale: float):
    """The recovery law whose ankle QP (64) sees the contacts' CoP boxes scaled by
    ``law_scale`` while its realisation QP (and the whole-body QP) keep the scenario's
    boxes: a variant for the study, not the paper's (which uses one contact model)."""
    from dataclasses import replace

    from ecmp_viz.control.ankle_qp import AnkleQp, AnkleQpWeights
    from ecmp_viz.control.balance_law import STRICT, RecoveryBalance, RecoveryBalanceGains
    from ecmp_viz.geometry.contacts import SurfaceContact

    class SplitLaw(RecoveryBalance):
        def __call__(self, est, ref, contacts, boundary_direction_xy=None):
            self._full = tuple(contacts)
            small = [
                replace(c, cop_bounds=tuple(law_scale * v for v in c.cop_bounds))
                if isinstance(c, SurfaceContact) and c.cop_bounds is not None
                else c
                for c in contacts
            ]
            return super().__call__(est, ref, small, boundary_direction_xy)

        def _realiser_for(self, law, hip, height):
            r = self._realiser
            if r is None or r[0] is not law or r[1] != (hip, height):
                w = self.wbc_gains
                weights = AnkleQpWeights(
                    ecmp=1.0,
                    vertical=w.w_force_z * (1.0 if height else STRICT) / w.w_force_xy,
                    torque=w.w_torque * (1.0 if hip else STRICT) / w.w_force_xy,
                    orthogonal=1.0,
                    regularization=self.gains.realise_regularization,
                )
                qp = AnkleQp(
                    self._full, law.ankle_qp.kinds, weights, equalities="residual", snap_m=0.0
                )
                r = self._realiser = (law, (hip, height), qp)
            return r[2]

    g = RecoveryBalanceGains(k_nom_per_s=cfg.k_nom, k_hhv_per_s=cfg.k_hhv)
    return SplitLaw(g, cfg.strategies.hhv, cfg.strategies, cfg.wbc_gains)


def study(seconds: float = 2.6) -> list[dict]:
    """Exp. #1 under both push readings, with and without joint-limit rows, and with the
    catalogue's 90 % CoP box against TORO's foot, and the law on the 90 % box with the
    whole-body QP on the foot (:func:`_split_law`)."""
    from ecmp_viz.model.toro import FOOT_LENGTH_M, FOOT_WIDTH_M
    from ecmp_viz.sim.metrics import outcome
    from ecmp_viz.sim.runner import Simulation, scenario
    from ecmp_viz.sim.scene import Push
    from ecmp_viz.wbc.qp import Strategies, WbcGains

    pushes = {
        "0.5 s from 0.6 s (before)": Push(102.7, 180.0, 0.5, 0.6),
        "starts at 0.58 s": Push(102.7, 180.0, 0.511, 0.58),
        "peaks at 0.58 s": Push(102.7, 180.0, 0.511, 0.58 - 0.511 / 2),
    }
    feet = {"90 % box": 0.9, "foot": 1.0, "law 90 %": 1.0}
    variants = [(p, r, "90 % box") for p in pushes for r in (False, True)]
    variants += [("peaks at 0.58 s", r, "foot") for r in (False, True)]
    # the law's ankle set on the 90 % box, the whole-body QP on the foot (_split_law)
    variants += [("peaks at 0.58 s", True, "law 90 %")]
    out = []
    print(
        f"\nexp. #1 study ({seconds} s runs): ① ② ③ ④ [s]; reduced model; longest time a "
        "joint is within 5 mrad of its limit; RMS τ_y meas − cmd ③–④; lowest CoM; L_y min; "
        "trunk pitch min; max |shoulder pitch|; max sole tilt"
    )
    for label, rows, foot in variants:
        push = pushes[label]
        cfg = scenario(
            "balance-push",
            push=push,
            duration_s=seconds,
            cop_half_x=feet[foot] * FOOT_LENGTH_M / 2,
            cop_half_y=feet[foot] * FOOT_WIDTH_M / 2,
            wbc_gains=WbcGains(joint_limit_horizon_s=0.1 if rows else None),
        )
        sim = Simulation(cfg, balance=_split_law(cfg, 0.9) if foot == "law 90 %" else None)
        rec = sim.run()
        marks = _record_marks(rec)
        t = rec["time_ns"] * 1e-9
        # the reduced model: the controller's CoP box along the push
        lip, _ = lip_marks(
            push.magnitude,
            b_s=sim.setup.b,
            mass_kg=sim.robot.mass,
            edge_m=cfg.cop_half_x * (0.9 if foot == "law 90 %" else 1.0),
            t_end_s=seconds,
        )
        on_limit, joint = _limit_run_s(rec, sim)
        gap = None
        if marks["③"] is not None and marks["④"] is not None:
            w = (t >= marks["③"]) & (t < marks["④"])
            # MuJoCo's dL/dt (record's tau_c_measured, 20 ms mean) against τ_c,cmd
            meas = np.convolve(rec["tau_c_measured"][:, 1], np.ones(20) / 20, mode="same")
            gap = float(np.sqrt(np.mean((meas[w] - rec["tau_c_cmd"][w, 1]) ** 2)))
        names = sim.robot.joint_names
        shoulder = max(
            float(np.abs(rec["q"][:, 7 + names.index(f"{s}_shoulder_pitch")]).max())
            for s in ("left", "right")
        )
        row = {"push": label, "joint_limit_rows": rows, "cop_box": foot, "marks": marks}
        row |= {"lip": lip, "on_limit_s": on_limit, "on_limit_joint": joint}
        row |= {"rms_tau_y_gap_3_4_Nm": gap, "com_z_min_m": float(rec["com"][:, 2].min())}
        row |= {"l_y_min_Nms": float(rec["l_c"][:, 1].min())}
        row |= {"trunk_pitch_min_rad": float(_trunk_pitch(rec["base_quat_wxyz"]).min())}
        row |= {"shoulder_pitch_max_abs_rad": shoulder}
        tilt = max(float(rec[f"{s}_sole_tilt"].max()) for s in ("left", "right"))
        row |= {"sole_tilt_max_deg": float(np.degrees(tilt))}
        # sec. 6.2: "V̇_ankle > 0 for a period of time between ② and ③" (the DCM outside
        # the ankle set: the ankle strategy alone would not have sufficed)
        row |= {"vdot_ankle_positive_s": float(np.sum(rec["vdot"][:, 1] > 0.0)) * 1e-3}
        out.append(row)
        ms = " ".join(_f(marks[m]) for m in MARKS)
        ls = " ".join(_f(lip[m]) for m in MARKS)
        g = "—" if gap is None else f"{gap:.0f}"
        print(
            f"  {label:<26} rows {'on ' if rows else 'off'} {foot:<9}: {ms} | model {ls} | "
            f"limit {on_limit:.2f} s {joint or '—'} | RMS {g} N·m | CoM "
            f"{row['com_z_min_m']:.3f} m | L_y {row['l_y_min_Nms']:.1f} | trunk "
            f"{row['trunk_pitch_min_rad']:+.2f} | shoulder {shoulder:.2f} | tilt "
            f"{row['sole_tilt_max_deg']:.2f}° | V̇_ankle > 0 {row['vdot_ankle_positive_s']:.3f} s"
        )
    print("  ankle strategy only (the paper's push peaking at 0.58 s, rows on):")
    for foot, scale in feet.items():
        cfg = scenario(
            "balance-push",
            push=pushes["peaks at 0.58 s"],
            duration_s=seconds,
            strategies=Strategies.parse("ankle"),
            cop_half_x=scale * FOOT_LENGTH_M / 2,
            cop_half_y=scale * FOOT_WIDTH_M / 2,
        )
        res = outcome(
            Simulation(cfg, balance=_split_law(cfg, 0.9) if foot == "law 90 %" else None).run()
        )
        out.append({"ankle_only": True, "cop_box": foot, "recovered": res.recovered})
        out[-1] |= {"fell": res.fell, "max_dcm_error_m": res.max_dcm_error_m}
        print(
            f"    {foot:<9}: recovered {res.recovered}, fell {res.fell}, max DCM error "
            f"{res.max_dcm_error_m * 100:.1f} cm"
        )
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--exp1", type=Path, default=DEMO / "balance-push.mcap")
    ap.add_argument("--exp4", type=Path, default=DEMO / "multi-contact.mcap")
    ap.add_argument("--study", action="store_true", help="simulate exp. #1's variants (~1.5 min)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    res: dict[str, object] = {
        "exp1": report("exp. #1", args.exp1, EXP1_NARRATIVE),
        "exp4": report("exp. #4", args.exp4, EXP4_NARRATIVE),
    }
    if args.study:
        res["study"] = study()
    if args.json is not None:
        args.json.write_text(json.dumps(res, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
