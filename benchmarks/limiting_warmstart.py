"""Does a warm-started simplex give the limiting constraint of the interior point? (#17.1)

The limiting-constraint LP (:class:`ecmp_viz.analysis.limiting.SupportLP`) is solved by
HiGHS' interior point without crossover; its row weights y_i s_i use the duals *and*
the contacts' normal forces of that solution (the analytic centre of the optimal face:
a load split the optimum leaves free is shared). This script solves the same LPs of
consecutive 1 kHz frames with HiGHS' simplex warm-started from the previous frame's
optimal basis (``setBasis``) and compares the reported (constraint, contact) and the
active shares with the interior point's, and their CPU; and counts the frames whose
optimal face is a single point (where a vertex solution is the interior point's).

    python benchmarks/limiting_warmstart.py --log LOG.mcap [--start 500] [--frames 300]
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import ecmp_viz.analysis.limiting as L  # noqa: E402
from ecmp_viz.analysis.frame_analysis import analyze_frame  # noqa: E402
from ecmp_viz.geometry.coherent import CoherentProjector  # noqa: E402
from ecmp_viz.geometry.projection import new_highs, new_ipm_highs  # noqa: E402
from ecmp_viz.pipeline.analyze import frame_input  # noqa: E402
from loaders.reader import LogReader  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--log", required=True)
    ap.add_argument("--start", type=int, default=500)
    ap.add_argument("--frames", type=int, default=300)
    args = ap.parse_args()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with LogReader(args.log) as log:
            stop = min(len(log), args.start + args.frames)
            inputs = [
                frame_input(log.frame(i), log.meta, args.log, None) for i in range(args.start, stop)
            ]
    cpu = {"ipm": 0.0, "simplex": 0.0}
    mode = {"now": "ipm"}
    solve0, init0 = L.SupportLP.solve, L.SupportLP.__init__
    spx = new_highs()
    spx.setOptionValue("solver", "simplex")
    basis: list = [None]
    vertex: list = []  # (polyhedron, simplex duals) of each frame's LP
    path_dw: list[float] = []  # |w(presolve) - w(no presolve)| of the interior point

    def init(self, P, n, highs=None):  # noqa: ANN001
        init0(self, P, n, spx if mode["now"] == "simplex" else highs)
        b = basis[0]
        if mode["now"] == "simplex" and b is not None:
            if len(b.col_status) == spx.getNumCol() and len(b.row_status) == spx.getNumRow():
                spx.setBasis(b)

    def solve(self, b=None):  # noqa: ANN001
        t = time.process_time()
        out = solve0(self, b)
        cpu[mode["now"]] += time.process_time() - t
        if mode["now"] == "ipm" and b is None and out is not None:
            # the same LP by the same interior point without presolve: another path
            h0 = new_ipm_highs()
            h0.setOptionValue("presolve", "off")
            lp0 = L.SupportLP.__new__(L.SupportLP)
            init0(lp0, self._P, self._n, h0)
            other = solve0(lp0)
            if other is not None:
                path_dw.append(float(np.abs(other[1] - out[1]).max()))
        if mode["now"] == "simplex" and b is None:
            basis[0] = spx.getBasis()
            if out is not None:
                vertex.append((self._P, out[2]))
        return out

    L.SupportLP.__init__, L.SupportLP.solve = init, solve  # type: ignore[method-assign]
    res = {}
    for m in ("ipm", "simplex"):
        mode["now"] = m
        proj = CoherentProjector()
        res[m] = [
            analyze_frame(inp, projector=proj, per_kind=False).limiting_info for inp in inputs
        ]
    a, b = res["ipm"], res["simplex"]
    n = len(a)
    labels = sum((x.constraint, x.contact) != (y.constraint, y.contact) for x, y in zip(a, b))

    def share_diff(x, y) -> float:  # noqa: ANN001
        dx = {(k, c): v for k, c, v in x.active}
        dy = {(k, c): v for k, c, v in y.active}
        return max([abs(dx.get(g, 0.0) - dy.get(g, 0.0)) for g in set(dx) | set(dy)] or [0.0])

    d = [share_diff(x, y) for x, y in zip(a, b)]
    changes = sum(
        (a[i].constraint, a[i].contact) != (a[i - 1].constraint, a[i - 1].contact)
        for i in range(1, n)
    )
    print(f"{Path(args.log).name}: frames {args.start}..{stop - 1}, limiting LPs")
    print(f"  (constraint, contact) differs in {labels}/{n} frames")
    print(
        f"  active shares differ by more than 1e-3 in {sum(x > 1e-3 for x in d)}/{n} frames"
        f" (max {max(d):.3g}); the interior point's label changes {changes} times"
    )
    print(
        f"  CPU of the LP solves per frame: interior point {cpu['ipm'] / n * 1e3:.3f} ms, "
        f"warm simplex {cpu['simplex'] / n * 1e3:.3f} ms (x{cpu['ipm'] / cpu['simplex']:.2f})"
    )
    unique = 0
    for P, y in vertex:  # the optimal face is a point iff [C; rows with a dual] has rank n
        act = np.abs(y) > 1e-9 * max(float(np.abs(y).max()), 1e-300)
        rows = np.vstack([P.C, P.A[act]])
        unique += np.linalg.matrix_rank(rows, tol=1e-9 * float(np.abs(rows).max())) == P.n
    print(
        f"  the primal optimum is unique (rank test at the simplex vertex) in {unique}/{len(vertex)}"
        " frames: only there may a vertex stand for the interior point's solution"
    )
    print(
        f"  the interior point with presolve off: its wrench differs by up to {max(path_dw):.3g}"
        f" (N, N·m; median {np.median(path_dw):.3g}) — its point on a degenerate optimal face"
        " is the solver's path, not a property of the LP"
    )
    for i, (x, y) in enumerate(zip(a, b)):
        if (x.constraint, x.contact) != (y.constraint, y.contact):
            print(f"  frame {args.start + i}: {x.label} {x.active[:2]} vs {y.label} {y.active[:2]}")


if __name__ == "__main__":
    main()
