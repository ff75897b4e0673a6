"""Per-tick comparison of two source trees' simulation runs (state and command).

Runs each scenario once per tree, each in its own process with that tree first on
``sys.path`` (``PYTHONPATH=TREE``), saves the per-tick record (state q, v; the
balance law's command e_cmd, f_cmd, tau_c_cmd; the QP's torques and wrenches;
the measured wrenches) and prints, per field, the largest absolute deviation
and whether the two runs are bit-identical.

    python benchmarks/sim_identity.py --base /work/wt/base-sim \
        [--scenarios balance-push:1.2 walk-push:1.5]

``--base`` is a checkout of the code to compare with (e.g. ``git worktree add
--detach /tmp/base <commit>``); the other tree is this one (``--tree``).
Exit status 1 when a field differs by more than ``--atol``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

FIELDS = (
    "q",
    "v",
    "com",
    "dcm",
    "e_cmd",
    "e_nom",
    "e_ankle_xy",
    "f_cmd",
    "tau_c_cmd",
    "tau",
    "f_realized",
    "tau_c_realized",
    "qp_status",
    "phase",
    "vdot",
    "qp_wrench_left_sole",
    "qp_wrench_right_sole",
    "wrench_left_sole",
    "wrench_right_sole",
    "in_contact",
    "step_phase",
    "touchdown_xy",
)

_CHILD = """
import sys, numpy as np
from ecmp_viz.sim.runner import scenario
from ecmp_viz.sim.walking import simulation_for
name, seconds, out, fields = sys.argv[1], float(sys.argv[2]), sys.argv[3], sys.argv[4].split(",")
import ecmp_viz
print(ecmp_viz.__file__, file=sys.stderr)
rec = simulation_for(scenario(name)).run(seconds)
np.savez(out, **{f: rec[f] for f in fields if f in rec})
"""


def run_tree(tree: Path, name: str, seconds: float, out: Path) -> None:
    """Run one scenario with ``tree`` first on the path; the record to ``out`` (npz)."""
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1"}
    subprocess.run(
        [sys.executable, "-c", _CHILD, name, str(seconds), str(out), ",".join(FIELDS)],
        check=True,
        env=env,
        cwd=tree,
    )


def compare(a: Path, b: Path) -> dict[str, dict[str, float | bool]]:
    """Per field: max |a − b| and bit-identity (same shape required)."""
    out: dict[str, dict[str, float | bool]] = {}
    with np.load(a) as za, np.load(b) as zb:
        for f in za.files:
            x, y = za[f], zb[f]
            if x.shape != y.shape:
                out[f] = {"max_abs": float("inf"), "identical": False}
                continue
            dev = float(np.max(np.abs(x.astype(float) - y.astype(float)))) if x.size else 0.0
            out[f] = {"max_abs": dev, "identical": bool(np.array_equal(x, y))}
    return out


def main() -> int:
    """Run, compare, print."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--base", type=Path, required=True, help="tree to compare with")
    ap.add_argument("--tree", type=Path, default=Path(__file__).resolve().parents[1])
    ap.add_argument("--scenarios", nargs="+", default=["balance-push:1.2", "walk-push:1.5"])
    ap.add_argument("--atol", type=float, default=0.0)
    ap.add_argument("--json", type=Path, default=None, help="also write the table here")
    args = ap.parse_args()
    table = {}
    worst = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for spec in args.scenarios:
            name, _, secs = spec.partition(":")
            seconds = float(secs or 1.0)
            pa, pb = Path(tmp) / f"{name}-base.npz", Path(tmp) / f"{name}-tree.npz"
            run_tree(args.base, name, seconds, pa)
            run_tree(args.tree, name, seconds, pb)
            res = compare(pa, pb)
            table[spec] = res
            dev = max(r["max_abs"] for r in res.values())
            same = all(r["identical"] for r in res.values())
            worst = max(worst, dev)
            print(f"{spec}: max deviation {dev:.3g} over {len(res)} fields; bit-identical: {same}")
            for f, r in res.items():
                if not r["identical"]:
                    print(f"    {f:24s} max |Δ| {r['max_abs']:.3g}")
    if args.json is not None:
        args.json.write_text(json.dumps(table, indent=1))
    return 1 if worst > args.atol else 0


if __name__ == "__main__":
    sys.exit(main())
