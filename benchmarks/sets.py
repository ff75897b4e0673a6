"""Per-frame cost of every eCMP set (issue 2): exact (fast + reference) and the paper's QP.

Same frames for every method, in one run: double support, 79.2 kg, feet
0.19 m × 0.095 m, Δz 0.9 m, random CoM offsets, τ_c, e_z and a DCM error, so
each frame computes the four per-constraint polygons, the combined one and the
recovering set. Prints median and p95 per frame and the ratio to the reference
(HiGHS support-LP expansion) measured in the same process.

The baseline of the default path (issue 12: within 10 %) is the same
``compute_sets`` of an older commit (``--baseline-rev``, default the merge-base
with ``main``), its ``projection.py``, ``fallback.py``, ``shadow.py`` and ``sets.py`` loaded from git into this
process next to the current ones; the two are timed interleaved, frame by
frame. A second block times both on every frame of a real log (``--log``, at
``--log-rate`` Hz) and counts the polygons whose fast path fell back, and why.

    python benchmarks/sets.py [--frames 200] [--qp-frames 5] [--directions 72]
                              [--baseline-rev REV] [--log LOG.mcap] [--log-rate HZ]
"""

from __future__ import annotations

import argparse
import collections
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's ecmp_viz, not an installed one

from ecmp_viz.geometry import polygon as P  # noqa: E402
from ecmp_viz.geometry.contacts import SurfaceContact  # noqa: E402
from ecmp_viz.geometry.frame import Frame  # noqa: E402
from ecmp_viz.geometry.sets import compute_sets  # noqa: E402
from ecmp_viz.spatial import rotation_from_rpy  # noqa: E402


def frames(n: int, seed: int = 0) -> list[Frame]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        feet = tuple(
            SurfaceContact(
                name,
                [rng.uniform(-0.05, 0.05), y, 0.0],
                rotation_from_rpy(0, 0, rng.uniform(-0.2, 0.2)),
                0.095,
                0.0475,
                rng.uniform(0.3, 0.8),
            )
            for name, y in (("left", 0.1), ("right", -0.1))
        )
        com = np.r_[rng.uniform(-0.04, 0.04, 2), 0.9]
        out.append(
            Frame.from_delta_z(
                79.2,
                com,
                0.9,
                e_z=rng.uniform(-0.3, 0.05),
                tau_c=rng.uniform(-15, 15, 3),
                contacts=feet,
                dcm=com + np.r_[rng.uniform(-0.1, 0.1, 2), 0.0],
                dcm_desired=np.r_[0.0, 0.0, 0.9],
            )
        )
    return out


#: The modules of the default path loaded from the baseline commit, in import order.
NAMES = ("projection", "fallback", "shadow", "sets")


def load_baseline(rev: str):
    """``compute_sets`` of commit ``rev`` (its projection, fallback, shadow and sets modules).

    None without git. The old modules import each other (not the current ones).
    """
    tmp = Path(tempfile.mkdtemp(prefix="ecmp-baseline-"))
    mods = {}
    try:
        for name in NAMES:
            src = subprocess.run(
                ["git", "-C", str(ROOT), "show", f"{rev}:ecmp_viz/geometry/{name}.py"],
                check=True,
                capture_output=True,
                text=True,
            ).stdout
            (tmp / f"baseline_{name}.py").write_text(src)
    except (OSError, subprocess.CalledProcessError) as exc:
        print(f"no baseline ({rev}): {exc}")
        return None
    current = {n: sys.modules[f"ecmp_viz.geometry.{n}"] for n in NAMES}
    try:
        for name in NAMES:
            spec = importlib.util.spec_from_file_location(
                f"baseline_{name}", tmp / f"baseline_{name}.py"
            )
            mod = importlib.util.module_from_spec(spec)
            sys.modules[spec.name] = mod  # dataclasses look their module up
            spec.loader.exec_module(mod)
            mods[name] = mod
            sys.modules[f"ecmp_viz.geometry.{name}"] = mod  # for the next old module
    finally:
        for n, m in current.items():
            sys.modules[f"ecmp_viz.geometry.{n}"] = m
    return mods["sets"].compute_sets


def interleaved(fns, items) -> tuple[list[np.ndarray], list[list]]:
    """Time every fn on every item, alternating fns per item (same load for all)."""
    times = [[] for _ in fns]
    results = [[] for _ in fns]
    for i, it in enumerate(items):
        order = range(len(fns)) if i % 2 == 0 else reversed(range(len(fns)))
        for j in order:  # alternate who goes first (no position bias)
            t = time.perf_counter()
            out = fns[j](it)
            times[j].append(time.perf_counter() - t)
            results[j].append(out)
    return [np.array(t) for t in times], results


def fallback_counts(results) -> collections.Counter:
    """(method, reason) of every polygon whose fast path fell back."""
    c: collections.Counter = collections.Counter()
    for r in results:
        for why in getattr(r, "fallbacks", {}).values():
            method, _, reason = why.partition(": ")
            c[(method, reason.split(":")[1].strip() if ":" in reason else reason)] += 1
    return c


def log_frames(path: str, rate_hz: float):
    from server.sources import frames_from_log

    return [pf.scenario for pf in frames_from_log(path, rate_hz=rate_hz).frames]


def timeit(fn, items) -> tuple[np.ndarray, list]:
    times, results = [], []
    for it in items:
        t = time.perf_counter()
        results.append(fn(it))
        times.append(time.perf_counter() - t)
    return np.array(times), results


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--qp-frames", type=int, default=5)
    ap.add_argument("--directions", type=int, default=72)
    ap.add_argument("--baseline-rev", default=None, help="default: merge-base with main")
    ap.add_argument("--log", default=str(ROOT / "assets/demo/roller-board.mcap"))
    ap.add_argument("--log-rate", type=float, default=20.0)
    args = ap.parse_args()
    rev = args.baseline_rev
    if rev is None:
        rev = (
            subprocess.run(
                ["git", "-C", str(ROOT), "merge-base", "HEAD", "main"],
                capture_output=True,
                text=True,
            ).stdout.strip()
            or "main"
        )
    old_sets = load_baseline(rev)
    fs = frames(args.frames)
    compute_sets(fs[0])  # warm up imports
    compute_sets(fs[0], backend="reference")
    fns = [lambda f: compute_sets(f, backend="auto")]
    if old_sets is not None:
        old_sets(fs[0])
        fns.append(lambda f: old_sets(f, backend="auto"))
    ts, rs = interleaved(fns, fs)
    t_fast, r_fast = ts[0], rs[0]
    t_ref, r_ref = timeit(lambda f: compute_sets(f, backend="reference"), fs)
    worst = max(
        P.hausdorff(a.polygons[k], b.polygons[k])
        for a, b in zip(r_fast, r_ref)
        for k in ("cop", "friction", "torsion_upper", "torsion_lower", "feasible", "recovering")
    )
    compute_sets(fs[0], method="qp", directions=4)  # compile the DPP problems
    t_qp, _ = timeit(
        lambda f: compute_sets(f, method="qp", directions=args.directions), fs[: args.qp_frames]
    )

    def row(name, t):
        med, p95 = np.median(t) * 1e3, np.percentile(t, 95) * 1e3
        ratio = np.median(t_ref) / np.median(t)
        print(
            f"{name:<38} median {med:8.2f} ms   p95 {p95:8.2f} ms   speed vs reference x{ratio:6.2f}"
        )

    print(f"{len(fs)} double-support frames (5 polygons + recovering set each)")
    row("exact, shadow-vertex (default)", t_fast)
    if old_sets is not None:
        row(f"exact, default path of {rev[:10]}", ts[1])
        print(
            f"default path vs {rev[:10]} (same frames, interleaved): "
            f"median x{np.median(ts[0]) / np.median(ts[1]):.3f}, "
            f"total x{ts[0].sum() / ts[1].sum():.3f} (time new / old)"
        )
    row("exact, reference (HiGHS expansion)", t_ref)
    row(f"paper's QP, {args.directions} dirs ({len(t_qp)} frames)", t_qp)
    print(f"max Hausdorff distance shadow vs reference: {worst:.2e} m")
    print(f"frames/s on one core (default): {1.0 / np.median(t_fast):.0f}")
    fb = fallback_counts(r_fast)
    print(f"fallbacks of the fast path: {sum(fb.values())} of {5 * len(fs)} polygons")
    if args.log:
        scs = log_frames(args.log, args.log_rate)
        lfns = [lambda s: compute_sets(s.frame, constraints=s.constraints)]
        if old_sets is not None:
            lfns.append(lambda s: old_sets(s.frame, constraints=s.constraints))
        try:
            lt, lr = interleaved(lfns, scs)
        except Exception as exc:  # noqa: BLE001 - the old path may raise on a real frame
            print(f"{Path(args.log).name}: the baseline raised ({type(exc).__name__}: {exc})")
            lt, lr = interleaved(lfns[:1], scs)
        name = f"{Path(args.log).name} at {args.log_rate:g} Hz ({len(scs)} frames)"
        print(f"{name}: default median {np.median(lt[0]) * 1e3:.2f} ms, total {lt[0].sum():.2f} s")
        if len(lt) > 1:
            print(
                f"{name}: {rev[:10]} median {np.median(lt[1]) * 1e3:.2f} ms, total {lt[1].sum():.2f} s"
            )
        fb = fallback_counts(lr[0])
        n_snap = sum(r.snapped for r in lr[0])
        print(
            f"{name}: snapped {n_snap} frames; fallbacks {sum(fb.values())} of {5 * len(scs)} polygons"
        )
        for (method, why), n in fb.most_common(8):
            print(f"    {n:4d}  answered by {method}; fast path: {why}")


if __name__ == "__main__":
    main()
