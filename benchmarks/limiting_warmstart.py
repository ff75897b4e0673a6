"""The limiting constraint by support gains (warm simplex) vs the interior point (#17.1).

``ecmp_viz.analysis.limiting`` weighs each active (family, contact) group by the
support's gain when only that group is relaxed (LP optimal values, so the answer is
the solver's no matter how it gets there), solved with HiGHS' simplex warm-started
from the previous LP's basis. This script records the limiting-constraint calls of
``analyze_frame`` on real frames and, on each:

- times the new call (the sequence's simplex instance, as ``analyze_log``'s workers
  run it) against the interior-point definition of ``--baseline-rev`` (its
  ``limiting.py`` loaded from git, one cleared IPM instance, as that commit's workers
  ran it), interleaved in the same process;
- compares the labels: new vs the baseline (and how the changed frames split: the
  family or only the contact), and the new definition under other solvers/paths
  (a new instance, presolve off, the interior point with crossover);
- repeats the new definition at ε/2: labels, and how far the gains are from
  halving (the relaxed value is linear in ε only on a first piece).

    python benchmarks/limiting_warmstart.py --log LOG.mcap [--start 500] [--frames 300]
        [--step 1] [--baseline-rev integ] [--talos]
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import ecmp_viz.analysis.limiting as L  # noqa: E402
from ecmp_viz.geometry.projection import new_ipm_highs, new_simplex_highs  # noqa: E402

sys.path.insert(0, str(ROOT / "tests"))  # the recorder the tests use
from limiting_calls import limiting_calls  # noqa: E402


def load_old(rev: str):  # noqa: ANN201
    src = subprocess.run(
        ["git", "-C", str(ROOT), "show", f"{rev}:ecmp_viz/analysis/limiting.py"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    path = Path(tempfile.mkdtemp(prefix="ecmp-limiting-")) / "baseline_limiting.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("baseline_limiting", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["baseline_limiting"] = mod
    spec.loader.exec_module(mod)
    return mod


def lab(x) -> tuple:  # noqa: ANN001
    return (x.constraint, x.contact)


def share_diff(x, y) -> float:  # noqa: ANN001
    dx = {(k, c): v for k, c, v in x.active}
    dy = {(k, c): v for k, c, v in y.active}
    return max([abs(dx.get(g, 0.0) - dy.get(g, 0.0)) for g in set(dx) | set(dy)] or [0.0])


def compare(name: str, calls: list, old) -> dict:  # noqa: ANN001
    warm, ipm_old = new_simplex_highs(), new_ipm_highs()
    cpu = {"new": 0.0, "old": 0.0}
    lps = [0]
    active0 = L._active_rows

    def counted(*a):  # noqa: ANN002, ANN202  (called after each HiGHS run of a block LP)
        lps[0] += 1
        return active0(*a)

    new, base = [], []
    for k, (fr, p, kw) in enumerate(calls):
        for who in ("new", "old") if k % 2 == 0 else ("old", "new"):
            t = time.process_time()
            if who == "new":
                L._active_rows = counted  # type: ignore[assignment]
                new.append(L.limiting_constraint(fr, p, highs=warm, **kw))
                L._active_rows = active0  # type: ignore[assignment]
            else:
                ipm_old.clearSolver()
                base.append(old.limiting_constraint(fr, p, highs=ipm_old, **kw))
            cpu[who] += time.process_time() - t
    out = {"frames": len(calls), "cpu": cpu, "highs_runs": lps[0]}
    has = [i for i, x in enumerate(new) if x.constraint is not None]
    out["labelled"] = len(has)
    ch = [i for i in has if lab(new[i]) != lab(base[i])]
    out["changed"] = ch
    out["family_changed"] = [i for i in ch if new[i].constraint != base[i].constraint]
    # the same definition on other paths
    paths = {}
    for what in ("cold", "presolve off", "ipm + crossover"):
        diff, sd = 0, 0.0
        for i in has:
            fr, p, kw = calls[i]
            if what == "ipm + crossover":
                h = new_ipm_highs()
                h.setOptionValue("run_crossover", "on")
            else:
                h = new_simplex_highs()
                if what == "presolve off":
                    h.setOptionValue("presolve", "off")
            L._LAST_BASIS.clear()  # no basis guess: the solver of this path decides
            x = L.limiting_constraint(fr, p, highs=h, **kw)
            diff += lab(x) != lab(new[i])
            sd = max(sd, share_diff(x, new[i]))
        paths[what] = (diff, sd)
    out["paths"] = paths
    # ε/2: labels and gains
    ratios: list[float] = []
    bv = L.block_values

    def both(lp, blocks, eps, highs=None):  # noqa: ANN001, ANN202
        a, b = bv(lp, blocks, eps, highs), bv(lp, blocks, eps / 2, highs)
        if a is not None and b is not None and len(blocks) > 1 and not blocks[0]:
            ga, gb = a[0][1:] - a[0][0], b[0][1:] - b[0][0]
            top = max(float(ga.max()), 0.0)
            for x, z in zip(ga, gb):
                if x > L.GAIN_MIN_M and x >= 1e-2 * top:
                    ratios.append(x / (2.0 * z) if z > 0 else np.inf)
        return a

    eps0, half = L.RELAX_EPS, 0
    L.block_values = both  # type: ignore[assignment]
    for i in has:
        fr, p, kw = calls[i]
        L.limiting_constraint(fr, p, **kw)
    L.block_values, L.RELAX_EPS = bv, eps0 / 2  # type: ignore[assignment]
    for i in has:
        fr, p, kw = calls[i]
        half += lab(L.limiting_constraint(fr, p, **kw)) != lab(new[i])
    L.RELAX_EPS = eps0
    out["half_label"] = half
    out["ratios"] = np.array(ratios)
    flick = {
        w: sum(lab(s[i]) != lab(s[i - 1]) for i in range(1, len(s)))
        for w, s in (("new", new), ("old", base))
    }
    out["flicker"] = flick
    n = len(calls)
    print(f"{name}: {n} limiting calls ({len(has)} with a label)")
    print(
        f"  label vs the interior point's definition: {len(ch)}/{len(has)} differ, of which "
        f"{len(out['family_changed'])} in the family (the rest: the contact only)"
    )
    for what, (d, sd) in paths.items():
        print(f"  new definition, {what:<16}: labels differ {d}/{len(has)}, shares by <= {sd:.2g}")
    r = out["ratios"]
    if len(r):
        dev = np.abs(r - 1.0)
        print(
            f"  ε/2 = {eps0 / 2:g}: labels differ {half}/{len(has)}; gains (>= 1 % of the"
            f" largest) g(ε)/(2 g(ε/2)): median {np.median(r):.4f}, within 1 % in"
            f" {int((dev <= 0.01).sum())}/{len(r)}, max deviation {dev.max():.3g}"
        )
    print(f"  label changes between consecutive calls: new {flick['new']}, old {flick['old']}")
    print(
        f"  CPU per call: new {cpu['new'] / n * 1e3:.3f} ms (HiGHS ran in"
        f" {lps[0]}/{n} calls; else the last basis was optimal), interior point {cpu['old'] / n * 1e3:.3f} ms,"
        f" x{cpu['old'] / cpu['new']:.2f}; load average {os.getloadavg()[0]:.1f}"
    )
    for i in ch[:6]:
        print(
            f"    call {i}: {new[i].label} {[(k, c, round(v, 3)) for k, c, v in new[i].active[:2]]}"
            f" vs {base[i].label} {[(k, c, round(v, 3)) for k, c, v in base[i].active[:2]]}"
        )
    return out


def talos_logs(tmp: Path) -> list[str]:
    spec = importlib.util.spec_from_file_location(
        "talos_rollouts", ROOT / "examples" / "talos_rollouts.py"
    )
    assert spec is not None and spec.loader is not None
    gen = importlib.util.module_from_spec(spec)
    sys.modules["talos_rollouts"] = gen
    spec.loader.exec_module(gen)
    from loaders.rollout import import_rollout

    out = []
    for name, case in gen.CASES.items():
        r = gen.simulate(case)
        npz, _ = r.save(tmp)
        out.append(
            str(import_rollout(npz, gen.TALOS, tmp / f"{name}.mcap", feet=gen.feet_spec(r.case.mu)))
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--log", action="append", default=[])
    ap.add_argument("--start", type=int, default=0)
    ap.add_argument("--frames", type=int, default=0, help="0: to the end")
    ap.add_argument("--step", type=int, default=1)
    ap.add_argument("--baseline-rev", default="integ")
    ap.add_argument(
        "--talos", action="store_true", help="also the Talos rollouts (500 Hz, every 5th)"
    )
    args = ap.parse_args()
    old = load_old(args.baseline_rev)
    logs = [(p, args.start, args.frames, args.step) for p in args.log]
    if args.talos:
        logs += [(p, 0, 0, 5) for p in talos_logs(Path(tempfile.mkdtemp(prefix="ecmp-talos-")))]
    tot = {"labelled": 0, "changed": 0, "family": 0, "new": 0.0, "old": 0.0, "n": 0}
    for path, start, frames, step in logs:
        out = compare(
            Path(path).name, limiting_calls(path, start, step, frames if frames > 0 else None), old
        )
        tot["labelled"] += out["labelled"]
        tot["changed"] += len(out["changed"])
        tot["family"] += len(out["family_changed"])
        tot["new"] += out["cpu"]["new"]
        tot["old"] += out["cpu"]["old"]
        tot["n"] += out["frames"]
    if len(logs) > 1:
        print(
            f"all: labels differ {tot['changed']}/{tot['labelled']} ({tot['family']} in the family);"
            f" CPU per call new {tot['new'] / tot['n'] * 1e3:.3f} ms vs"
            f" {tot['old'] / tot['n'] * 1e3:.3f} ms (x{tot['old'] / tot['new']:.2f})"
        )


if __name__ == "__main__":
    main()
