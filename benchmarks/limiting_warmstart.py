"""Does a warm-started simplex give the limiting constraint of the interior point? (#17.1)

The limiting-constraint LP (:class:`ecmp_viz.analysis.limiting.SupportLP`) is solved by
HiGHS' interior point without crossover; its row weights y_i s_i use the duals *and*
the contacts' normal forces of that solution (the analytic centre of the optimal face:
a load split the optimum leaves free is shared). This script solves the same LPs of
consecutive 1 kHz frames with HiGHS' simplex warm-started from the previous frame's
optimal basis (``setBasis``) and compares the reported (constraint, contact) and the
active shares with the interior point's, and their CPU.

    python benchmarks/limiting_warmstart.py --log LOG.mcap [--start 500] [--frames 300]
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import ecmp_viz.analysis.limiting as L  # noqa: E402
from ecmp_viz.analysis.frame_analysis import analyze_frame  # noqa: E402
from ecmp_viz.geometry.coherent import CoherentProjector  # noqa: E402
from ecmp_viz.geometry.projection import new_highs  # noqa: E402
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
        if mode["now"] == "simplex" and b is None:
            basis[0] = spx.getBasis()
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
    for i, (x, y) in enumerate(zip(a, b)):
        if (x.constraint, x.contact) != (y.constraint, y.contact):
            print(f"  frame {args.start + i}: {x.label} {x.active[:2]} vs {y.label} {y.active[:2]}")


if __name__ == "__main__":
    main()
