"""What the ankle set's section changes in ``analyze``: the law's (e_z, τ_c) vs the commanded.

Runs :func:`ecmp_viz.pipeline.analyze.analyze_log` (one worker, in this process) on each
log twice: as shipped (the ankle set at the law's section, ``controller.law``) and with
the law's values hidden from the analysis (the commanded / realised section: what the
analysis did before, and does on logs without ``controller.law``). Prints, per log, how
many analysed frames' limiting constraint (and its contact) and strategy phase change,
how far the ankle set's centroid moves, and the summary fields that change.

    python benchmarks/ankle_section_effect.py [LOG.mcap ...]   # default: assets/demo/*.mcap
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ecmp_viz.pipeline import analyze as an  # noqa: E402


def _centroid(p: Any) -> np.ndarray | None:
    """Area centroid of a CCW polygon [[x, y], ...] (None: fewer than 3 vertices)."""
    q = np.asarray(p or [], float)
    if len(q) < 3:
        return None
    x, y = q[:, 0], q[:, 1]
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    c = x * y1 - x1 * y
    a = c.sum() / 2
    if abs(a) < 1e-14:
        return q.mean(axis=0)
    return np.array([((x + x1) * c).sum(), ((y + y1) * c).sum()]) / (6 * a)


def _commanded_only(orig):
    def frame_input(lf, meta, source, prev):
        inp = orig(lf, meta, source, prev)
        if inp.controller is None:
            return inp
        return replace(inp, controller=replace(inp.controller, e_z_law=None, tau_c_law=None))

    return frame_input


def _run(log: Path, out: Path, law: bool) -> tuple[dict[str, Any], dict[int, dict[str, Any]]]:
    orig = an.frame_input
    if not law:
        an.frame_input = _commanded_only(orig)
    try:
        summary = an.analyze_log(log, out, workers=1)
    finally:
        an.frame_input = orig
    return summary, {r["t_ns"]: r for r in an.read_analysis_mcap(out / "analysis.mcap")}


def compare(log: Path, tmp: Path) -> dict[str, Any]:
    s_cmd, r_cmd = _run(log, tmp / f"{log.stem}-commanded", law=False)
    s_law, r_law = _run(log, tmp / f"{log.stem}-law", law=True)
    ts = sorted(set(r_cmd) & set(r_law))
    lim = sum(r_cmd[t]["limiting_constraint"] != r_law[t]["limiting_constraint"] for t in ts)
    con = sum(
        (r_cmd[t]["limiting"] or {}).get("contact") != (r_law[t]["limiting"] or {}).get("contact")
        for t in ts
    )
    phase = sum(r_cmd[t]["phase"] != r_law[t]["phase"] for t in ts)
    shifts = []
    for t in ts:
        a, b = _centroid(r_cmd[t]["ankle"]), _centroid(r_law[t]["ankle"])
        if a is not None and b is not None:
            shifts.append(float(np.linalg.norm(b - a)))
    changed = {
        k: (s_cmd.get(k), s_law.get(k))
        for k in ("limiting_constraint", "phases", "fell", "autopsy")
        if s_cmd.get(k) != s_law.get(k)
    }
    return {
        "log": log.name,
        "frames": len(ts),
        "section": s_law.get("ankle_section"),
        "limiting_changed": lim,
        "limiting_contact_changed": con,
        "phase_changed": phase,
        "centroid_shift_max_mm": round(1e3 * max(shifts, default=0.0), 2),
        "centroid_shift_median_mm": round(1e3 * float(np.median(shifts)) if shifts else 0.0, 3),
        "summary_changed": sorted(changed),
        "limiting_s": {
            "commanded": s_cmd.get("limiting_constraint"),
            "law": s_law.get("limiting_constraint"),
        },  # fmt: skip
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("logs", nargs="*", type=Path)
    args = ap.parse_args()
    logs = args.logs or sorted((ROOT / "assets" / "demo").glob("*.mcap"))
    with tempfile.TemporaryDirectory() as d:
        for log in logs:
            print(json.dumps(compare(log, Path(d))), flush=True)


if __name__ == "__main__":
    main()
