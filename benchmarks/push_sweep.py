"""Simulation #1 of the paper: maximum recoverable push while walking in place (fig. 18).

    python benchmarks/push_sweep.py [--directions 24] [--variants ankle,ankle+step,ankle+hhv,all]
                                    [--workers N] [--resolution 0.5] [--out DIR]
                                    [--only 0,15,150]   (a subset of directions [deg])
                                    [--criterion ours|paper]

Walking in place (T_SS 0.7 s, T_DS 0.2 s, scenario ``walk-in-place``), a 0.1 s
half-sine push at the pelvis 0.25 s into the swing of the second right-stance
step, directions every 360°/N (0° = +x, 180° = a push from the front), the
impulse found by bisection to ``--resolution`` N·s, for the variants

    ankle        the ankle strategy only (Δe_hhv = 0, no step adjustment)
    ankle+step   + the step strategy (eqs. 75–78)
    ankle+hhv    + hip and height variation (eq. 74), k_hhv = 1 (``K_HHV``: no step)
    all          everything (the paper's proposed method)

Recovered, ``--criterion ours`` (default; :func:`ecmp_viz.sim.metrics.push_outcome`):
no fall, no foot slip (< 5 mm within a contact), |Δξ| never over
``metrics.DIVERGED_DCM_M`` (0.3 m) and walking resumed with the DCM error under
2 cm from the end of the second single support after the pushed one to the end
of the run; Δξ is against the current support's reference (the step-adjusted
plan during a swing, the plan re-anchored at the landed foot after it), so a
robot that stepped and walks on in place is recovered. ``--criterion paper``
(:func:`ecmp_viz.sim.metrics.paper_outcome`): the push does not make the robot
fall (the paper's "maximum recoverable push", sec. 6.1): no fall (no body but the feet
touches the ground, the pose rule of :func:`ecmp_viz.sim.metrics.fall`) until
``PAPER_EXTRA_S`` after the end of our run and the DCM
error stays under ``PAPER_FALL_DCM_M``; each such trial also reports our verdict
on the same run (``recovered_ours``, from the record up to the end of our run).

Speed: every run resumes from a snapshot taken 50 ms before the push (the
unpushed prefix is computed once per variant and worker process) and stops
as soon as a body but the feet touches the ground or |Δξ| exceeds 0.3 m
(``metrics.diverged``; such runs fall, tests/test_sim_push_criterion.py).

Resolution: bracketing by ×1.4 from ``--guess`` (18, 25.2, 35.3, 49.4, 69.1 N·s, the
same trials for every variant), then bisection until the largest recovered and the
smallest failed impulse are ≤ ``--resolution`` apart (0.5 N·s: final gaps 0.3–0.5);
the reported value is the largest recovered one, so it is 0–0.5 N·s below the
boundary, assuming the outcome is monotonic in the impulse (only tried impulses are
known). Cells (variant ×
direction) are spread over worker processes (default: every core).

Writes ``DIR/push_sweep.json`` ({"variants": {name: {"directions_deg": [...],
"max_impulse_Ns": [...], "mean_Ns": x}}, plus the settings, the trials and
the wall time), ``DIR/push_sweep.svg`` and ``DIR/push_sweep.png`` (a polar
plot like the paper's fig. 18, drawn with Pillow, a dev dependency already).
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

VARIANTS = {"ankle": "ankle", "ankle+step": "ankle,step", "ankle+hhv": "hhv", "all": "all"}
#: k_ξ,hhv per variant [1/s] (default: the scenario's walking value, 0.1, sec. 6). ankle+hhv
#: has no step strategy, so no step corrects the DCM error: the paper's case "without the
#: option of taking a step", where the hip/height strategies must return the DCM to the
#: ankle set and k_hhv > 0 is required (sec. 7.2.1); it gets the paper's balancing value.
K_HHV = {"ankle+hhv": 1.0}
#: Colours of the variants in the plot (paper fig. 18 order).
COLOURS = {
    "ankle": (31, 119, 180),
    "ankle+step": (44, 160, 44),
    "ankle+hhv": (255, 127, 14),
    "all": (148, 103, 189),
}
PAPER_MEANS_NS = {"ankle": 13.5, "ankle+step": 20.2, "ankle+hhv": 20.3, "all": 25.2}
PUSH_DURATION_S = 0.1
PUSH_INTO_SWING_S = 0.25
#: The pushed step: footstep 2, the second right-stance single support.
PUSHED_STEP = 2
SNAPSHOT_LEAD_S = 0.05
DCM_TOL_M = 0.02
MAX_IMPULSE_NS = 80.0
#: --criterion paper: the run goes on this long after our end time [s] ...
PAPER_EXTRA_S = 1.0
#: ... and stops (a fall) only when a body touches the ground or |Δξ| exceeds this [m].
PAPER_FALL_DCM_M = 0.5
CRITERIA = ("ours", "paper")

_CACHE: dict = {}  # per worker process: variant -> (simulation, snapshot)


def timing(cfg=None) -> dict:  # noqa: ANN001
    """Push start, snapshot time, check-from time and run end of the sweep [s]."""
    from ecmp_viz.sim.runner import scenario

    w = (cfg or scenario("walk-in-place")).walk
    t_push = w.swing_start_s(PUSHED_STEP) + PUSH_INTO_SWING_S
    # end of the second single support after the pushed one
    t_check = w.swing_start_s(PUSHED_STEP + 2) + w.t_ss_s
    return {
        "push_start_s": t_push,
        "snapshot_s": t_push - SNAPSHOT_LEAD_S,
        "check_from_s": t_check,
        "end_s": t_check + 0.3,
    }


def _sim_for(variant: str):  # noqa: ANN202
    from ecmp_viz.sim.runner import scenario
    from ecmp_viz.sim.walking import WalkingSimulation
    from ecmp_viz.wbc.qp import Strategies

    hit = _CACHE.get(variant)
    if hit is None:
        cfg = replace(scenario("walk-in-place"), strategies=Strategies.parse(VARIANTS[variant]))
        if variant in K_HHV:
            cfg = replace(cfg, k_hhv=K_HHV[variant])
        sim = WalkingSimulation(cfg)
        sim.run(timing(cfg)["snapshot_s"])
        hit = (sim, sim.snapshot())
        _CACHE[variant] = hit
    return hit


def trial(variant: str, direction_deg: float, impulse_Ns: float, criterion: str = "ours") -> dict:
    """One pushed run from the variant's snapshot; its outcome as a dict."""
    from ecmp_viz.sim.metrics import (
        DIVERGED_DCM_M,
        dcm_error_xy,
        diverged,
        fall,
        paper_outcome,
        push_outcome,
    )
    from ecmp_viz.sim.record import record_until
    from ecmp_viz.sim.world import Push

    sim, snap = _sim_for(variant)
    tm = timing(sim.config)
    peak = impulse_Ns / (2.0 / math.pi * PUSH_DURATION_S)  # half-sine
    sim.config = replace(
        sim.config, push=Push(peak, direction_deg, PUSH_DURATION_S, tm["push_start_s"])
    )
    sim.restore(snap)

    paper = criterion == "paper"
    fail_dcm = PAPER_FALL_DCM_M if paper else DIVERGED_DCM_M
    t_end = tm["end_s"] + (PAPER_EXTRA_S if paper else 0.0)

    def stop(rec, k):  # noqa: ANN001, ANN202
        a = rec.a
        return bool(a["other_contacts"][k] > 0) or diverged(
            a["dcm"][k], a["dcm_desired"][k], fail_dcm
        )

    full = sim.run(t_end - snap["time"], stop=stop)
    rec = record_until(full, tm["end_s"]) if paper else full
    out = push_outcome(rec, tm["check_from_s"], tm["end_s"], dcm_tol_m=DCM_TOL_M)
    ours = out.recovered
    extra: dict = {}
    if paper:
        t_fall = fall(full)[0]
        extra = {
            "recovered_ours": ours,
            "fell_at_s": None if t_fall is None else round(t_fall, 3),
            "max_dcm_error_run_m": round(float(np.max(dcm_error_xy(full))), 4),
        }
    return {
        "impulse_Ns": round(float(impulse_Ns), 4),
        "recovered": paper_outcome(full, t_end, PAPER_FALL_DCM_M) if paper else ours,
        **extra,
        "fell": out.fell,
        "max_slip_m": round(out.max_slip_m, 5),
        "max_dcm_error_m": round(out.max_dcm_error_m, 4),
        "final_dcm_error_m": round(out.final_dcm_error_m, 4),
        "touchdowns": len(rec["meta"]["walk"]["touchdowns"]),
        "t_end_s": round(float(full["time_ns"][-1]) * 1e-9, 3),
        # largest one-tick move of ξ^d: a reference glitch shows here (it was 0.3-0.4 m
        # before the late-touchdown fix of the gait scheduler)
        "max_ref_step_m": round(
            float(np.max(np.linalg.norm(np.diff(full["dcm_desired"][:, :2], axis=0), axis=1)))
            if len(full["time_ns"]) > 1
            else 0.0,
            4,
        ),
    }


def bisect_cell(args: tuple) -> dict:
    """Max recovered impulse of one (variant, direction) by bracketing + bisection."""
    variant, direction, resolution, guess, criterion = args
    t0 = time.perf_counter()
    trials = []

    def ok(imp: float) -> bool:
        r = trial(variant, direction, imp, criterion)
        trials.append(r)
        return r["recovered"]

    if ok(guess):  # bracket: lo recovered, hi not
        lo, hi = guess, None
        while hi is None:
            g = min(MAX_IMPULSE_NS, lo * 1.4)
            if g <= lo:
                hi = lo  # recovers the largest push tried
            elif ok(g):
                lo = g
            else:
                hi = g
    else:
        lo, hi = None, guess
        while lo is None:
            g = hi / 1.4
            if g < resolution:
                lo = 0.0
            elif ok(g):
                lo = g
            else:
                hi = g
    while hi - lo > resolution:
        mid = 0.5 * (lo + hi)
        if ok(mid):
            lo = mid
        else:
            hi = mid
    return {
        "variant": variant,
        "direction_deg": direction,
        "max_impulse_Ns": lo,
        "trials": trials,
        "wall_s": time.perf_counter() - t0,
    }


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def sweep(
    directions: int,
    variants: list[str],
    workers: int,
    resolution: float,
    guess: float = 18.0,
    only: list[float] | None = None,
    criterion: str = "ours",
) -> dict:
    """Run the sweep; returns the JSON document. ``only``: just these directions [deg]
    (a subset of the sweep, e.g. to check a change without the full 24 × 4 cells);
    ``criterion``: "ours" or "paper" (module docstring)."""
    bad = [v for v in variants if v not in VARIANTS]
    if bad:
        raise SystemExit(f"--variants: unknown {bad}; valid: {', '.join(VARIANTS)}")
    if criterion not in CRITERIA:
        raise SystemExit(f"--criterion: {criterion!r} not in {', '.join(CRITERIA)}")
    dirs = [360.0 * i / directions for i in range(directions)] if only is None else list(only)
    cells = [(v, d, resolution, guess, criterion) for v in variants for d in dirs]
    t0 = time.perf_counter()
    if workers <= 1:
        results = [bisect_cell(c) for c in cells]
    else:
        with mp.get_context("fork").Pool(workers, maxtasksperchild=None) as pool:
            results = list(pool.imap_unordered(bisect_cell, cells))
    wall = time.perf_counter() - t0
    from ecmp_viz.sim.runner import scenario

    doc: dict = {"variants": {}, "settings": {}, "cells": []}
    for v in variants:
        rows = sorted((r for r in results if r["variant"] == v), key=lambda r: r["direction_deg"])
        imps = [r["max_impulse_Ns"] for r in rows]
        doc["variants"][v] = {
            "directions_deg": [r["direction_deg"] for r in rows],
            "max_impulse_Ns": imps,
            "mean_Ns": round(float(np.mean(imps)), 3),
        }
    doc["cells"] = sorted(results, key=lambda r: (r["variant"], r["direction_deg"]))
    doc["settings"] = {
        "scenario": "walk-in-place",
        "directions_subset": only is not None,
        "pushed_step": PUSHED_STEP,
        **timing(),
        "push_duration_s": PUSH_DURATION_S,
        "push_profile": "half_sine",
        "k_hhv": {v: K_HHV.get(v, scenario("walk-in-place").k_hhv) for v in variants},
        "resolution_Ns": resolution,
        "dcm_tol_m": DCM_TOL_M,
        "criterion": criterion,
        **(
            {"paper_extra_s": PAPER_EXTRA_S, "paper_fall_dcm_m": PAPER_FALL_DCM_M}
            if criterion == "paper"
            else {}
        ),
        "workers": workers,
        "trials": sum(len(r["trials"]) for r in results),
        "wall_s": round(wall, 1),
        "paper_means_Ns": PAPER_MEANS_NS,
    }
    return doc


# ----------------------------------------------------------------------- the plot
def _polar_points(imps: list[float], dirs: list[float], scale: float, c: float) -> list:
    pts = []
    for r, d in zip(imps, dirs, strict=True):
        a = math.radians(d)
        pts.append((c + scale * r * math.cos(a), c - scale * r * math.sin(a)))
    return pts


def write_plot(doc: dict, png: Path, svg: Path, size: int = 640) -> None:
    """Polar plot of the max impulse per direction and variant (fig. 18): SVG and PNG."""
    var = doc["variants"]
    rmax = max([1.0] + [max(v["max_impulse_Ns"] or [0.0]) for v in var.values()])
    step = 10.0 if rmax > 25 else 5.0
    rings = [step * i for i in range(1, int(math.ceil(rmax / step)) + 1)]
    c = size / 2
    scale = (size / 2 - 60) / rings[-1]
    lines = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{size}" height="{size}">',
        f'<rect width="{size}" height="{size}" fill="white"/>',
    ]
    for r in rings:
        lines.append(
            f'<circle cx="{c}" cy="{c}" r="{r * scale:.1f}" fill="none" stroke="#ccc"/>'
            f'<text x="{c + 3}" y="{c - r * scale - 3:.1f}" font-size="11" fill="#666">'
            f"{r:g} Ns</text>"
        )
    for d in range(0, 360, 45):
        a = math.radians(d)
        x, y = c + (size / 2 - 50) * math.cos(a), c - (size / 2 - 50) * math.sin(a)
        lines.append(f'<line x1="{c}" y1="{c}" x2="{x:.1f}" y2="{y:.1f}" stroke="#eee"/>')
        tx, ty = c + (size / 2 - 35) * math.cos(a), c - (size / 2 - 35) * math.sin(a)
        lines.append(
            f'<text x="{tx:.1f}" y="{ty:.1f}" font-size="12" text-anchor="middle">{d}°</text>'
        )
    for k, (name, v) in enumerate(var.items()):
        pts = _polar_points(v["max_impulse_Ns"], v["directions_deg"], scale, c)
        rgb = "rgb({},{},{})".format(*COLOURS.get(name, (0, 0, 0)))
        path = " ".join(f"{x:.1f},{y:.1f}" for x, y in pts)
        lines.append(f'<polygon points="{path}" fill="none" stroke="{rgb}" stroke-width="2.5"/>')
        lines.append(
            f'<text x="12" y="{20 + 16 * k}" font-size="13" fill="{rgb}">'
            f"{name}: mean {v['mean_Ns']:.1f} Ns</text>"
        )
    lines.append("</svg>")
    svg.write_text("\n".join(lines))

    from PIL import Image, ImageDraw

    img = Image.new("RGB", (size, size), "white")
    dr = ImageDraw.Draw(img)
    for r in rings:
        R = r * scale
        dr.ellipse((c - R, c - R, c + R, c + R), outline=(200, 200, 200))
        dr.text((c + 3, c - R - 12), f"{r:g} Ns", fill=(100, 100, 100))
    for d in range(0, 360, 45):
        a = math.radians(d)
        x, y = c + (size / 2 - 50) * math.cos(a), c - (size / 2 - 50) * math.sin(a)
        dr.line((c, c, x, y), fill=(230, 230, 230))
        tx, ty = c + (size / 2 - 35) * math.cos(a), c - (size / 2 - 35) * math.sin(a)
        dr.text((tx - 10, ty - 6), f"{d} deg", fill=(0, 0, 0))
    for k, (name, v) in enumerate(var.items()):
        pts = _polar_points(v["max_impulse_Ns"], v["directions_deg"], scale, c)
        col = COLOURS.get(name, (0, 0, 0))
        if len(pts) >= 2:
            dr.line(pts + [pts[0]], fill=col, width=3)
        for x, y in pts:
            dr.ellipse((x - 3, y - 3, x + 3, y + 3), fill=col)
        dr.text((12, 10 + 16 * k), f"{name}: mean {v['mean_Ns']:.1f} Ns", fill=col)
    img.save(png)


def main(argv: list[str] | None = None) -> int:
    """CLI entry point."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--directions", type=int, default=24)
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--workers", type=int, default=_cores())
    ap.add_argument("--resolution", type=float, default=0.5, help="bisection resolution [N·s]")
    ap.add_argument("--guess", type=float, default=18.0, help="first impulse tried [N·s]")
    ap.add_argument("--out", type=Path, default=Path("push_sweep_out"))
    ap.add_argument(
        "--only",
        default=None,
        help="comma list of directions [deg] to run instead of the full sweep (a subset; "
        "the means then cover only these)",
    )
    ap.add_argument(
        "--criterion",
        default="ours",
        choices=CRITERIA,
        help="ours: no fall, no slip > 5 mm, |DCM error| <= 0.3 m, < 2 cm at the end; "
        "paper: no fall",
    )
    args = ap.parse_args(argv)
    if args.directions < 1 or args.resolution <= 0 or args.workers < 1:
        raise SystemExit("--directions, --resolution and --workers must be positive")
    only = None
    if args.only is not None:
        try:
            only = [float(x) for x in args.only.split(",") if x.strip()]
        except ValueError:
            raise SystemExit(f"--only: not a comma list of numbers: {args.only!r}") from None
        if not only or not all(math.isfinite(x) for x in only):
            raise SystemExit(f"--only: not a comma list of finite numbers: {args.only!r}")
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    args.out.mkdir(parents=True, exist_ok=True)
    doc = sweep(
        args.directions, variants, args.workers, args.resolution, args.guess, only, args.criterion
    )
    (args.out / "push_sweep.json").write_text(json.dumps(doc, indent=1))
    write_plot(doc, args.out / "push_sweep.png", args.out / "push_sweep.svg")
    for name, v in doc["variants"].items():
        paper = PAPER_MEANS_NS.get(name)
        print(f"{name:11s} mean {v['mean_Ns']:6.2f} N·s (paper {paper})", flush=True)
    print(f"wall {doc['settings']['wall_s']} s, {doc['settings']['trials']} trials", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
