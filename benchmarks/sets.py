"""Per-frame cost of every eCMP set (issue 2): exact (fast + reference) and the paper's QP.

Same frames for every method, in one run: double support, 79.2 kg, feet
0.19 m × 0.095 m, Δz 0.9 m, random CoM offsets, τ_c, e_z and a DCM error, so
each frame computes the four per-constraint polygons, the combined one and the
recovering set. Prints median and p95 per frame and the ratio to the reference
(HiGHS support-LP expansion) measured in the same process.

    python benchmarks/sets.py [--frames 200] [--qp-frames 5] [--directions 72]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ecmp_viz.geometry import polygon as P
from ecmp_viz.geometry.contacts import SurfaceContact, rotation_from_rpy
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.geometry.sets import compute_sets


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
    args = ap.parse_args()
    fs = frames(args.frames)
    compute_sets(fs[0])  # warm up imports
    compute_sets(fs[0], backend="reference")
    t_fast, r_fast = timeit(lambda f: compute_sets(f, backend="auto"), fs)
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
    row("exact, reference (HiGHS expansion)", t_ref)
    row(f"paper's QP, {args.directions} dirs ({len(t_qp)} frames)", t_qp)
    print(f"max Hausdorff distance shadow vs reference: {worst:.2e} m")
    print(f"frames/s on one core (default): {1.0 / np.median(t_fast):.0f}")


if __name__ == "__main__":
    main()
