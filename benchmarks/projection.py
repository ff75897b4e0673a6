"""Benchmark: shadow-vertex projection vs. the HiGHS support-LP expansion.

Runs both methods on the same random double-support frames (flat, tilted and
non-coplanar feet, half of them with a hand contact) in one process and prints
per-polygon and per-frame (the 5 polygons of ``compute_sets``) median / p95 times,
their ratio and the largest Hausdorff distance between the two results.

    python benchmarks/projection.py [--frames 200] [--seed 0]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ecmp_viz.geometry import polygon as poly  # noqa: E402
from ecmp_viz.geometry.constraints import KINDS  # noqa: E402
from ecmp_viz.geometry.projection import project  # noqa: E402
from ecmp_viz.geometry.shadow import project_auto, project_fast  # noqa: E402
from ecmp_viz.geometry.wrench import build_wrench_polyhedron  # noqa: E402
from tests.test_geometry_shadow import random_frame  # noqa: E402

KIND_SETS = [(k,) for k in KINDS] + [KINDS]


def _time(fn, args, repeat: int) -> tuple[float, object]:
    best = np.inf
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn(*args)
        best = min(best, time.perf_counter() - t0)
    return best, out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=3, help="best of N per call")
    opts = ap.parse_args(argv)
    rng = np.random.default_rng(opts.seed)
    supports = ("double_flat", "double_tilted", "double_noncoplanar")
    t_ref, t_fast, t_auto = [], [], []  # (frames, 5)
    hd_max, n_poly, n_empty, n_fallback, pivots = 0.0, 0, 0, 0, []
    for i in range(opts.frames):
        frame = random_frame(rng, supports[i % 3], with_hand=bool(i % 2))
        row_r, row_f, row_a = [], [], []
        for kinds in KIND_SETS:
            P = build_wrench_polyhedron(frame, kinds)
            args = (P.section(frame.com[:2]),)
            tr, ref = _time(project, args, opts.repeat)
            tf, fast = _time(project_fast, args, opts.repeat)
            ta, auto = _time(project_auto, args, opts.repeat)
            row_r.append(tr)
            row_f.append(tf)
            row_a.append(ta)
            n_poly += 1
            n_fallback += auto.fell_back
            pivots.append(fast.pivots)
            if ref.is_empty or fast.is_empty:
                n_empty += 1
                if ref.is_empty != fast.is_empty:
                    hd_max = np.inf
                continue
            hd_max = max(hd_max, poly.hausdorff(fast.vertices, ref.vertices))
        t_ref.append(row_r)
        t_fast.append(row_f)
        t_auto.append(row_a)
    R, F, A = (np.array(t) * 1e3 for t in (t_ref, t_fast, t_auto))  # ms

    def stats(name: str, x: np.ndarray) -> str:
        return f"{name:<22} median {np.median(x):7.3f} ms   p95 {np.percentile(x, 95):7.3f} ms"

    print(
        f"{opts.frames} double-support frames, {n_poly} polygons ({n_empty} empty), "
        f"best of {opts.repeat} per call"
    )
    for label, per in (("per polygon", lambda X: X.ravel()), ("per frame", lambda X: X.sum(1))):
        r, f, a = per(R), per(F), per(A)
        print(f"-- {label}")
        print(stats("reference (HiGHS)", r))
        print(stats("project_fast", f))
        print(stats("project_auto", a))
        print(
            f"{'ratio ref/fast':<22} median {np.median(r) / np.median(f):7.2f}x     "
            f"p95 {np.percentile(r, 95) / np.percentile(f, 95):7.2f}x"
        )
    print(f"max Hausdorff(fast, ref) = {hd_max:.3e} m")
    print(f"pivots per polygon: median {np.median(pivots):.0f}, max {np.max(pivots)}")
    print(f"project_auto fallbacks: {n_fallback} / {n_poly}")


if __name__ == "__main__":
    main()
