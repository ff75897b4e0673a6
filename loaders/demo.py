"""Regenerate the bundled demo logs: ``python -m loaders.demo [--out assets/demo]``.

Runs the paper's experiments #1, #2 and #4 (``balance-push``, ``roller-board``,
``multi-contact``) with their default pushes, once with all strategies
(recovered) and once ankle-only (not recovered), and writes each as an MCAP
log decimated to 100 Hz (``stride`` 10 ticks), about 0.5 MB per log:

    assets/demo/<scenario>.mcap          all strategies
    assets/demo/<scenario>-ankle.mcap    ankle strategy only

It prints one JSON line per log (the ``ecmp-viz simulate`` outcome). The runs
are deterministic on one machine; MuJoCo and BLAS builds may differ in the
last digits elsewhere.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

from ecmp_viz.sim.cli import summary
from ecmp_viz.sim.metrics import outcome
from ecmp_viz.sim.runner import scenario
from ecmp_viz.sim.walking import simulation_for
from ecmp_viz.wbc.qp import Strategies
from loaders.sim_log import write_log

DEMO_SCENARIOS = ("balance-push", "roller-board", "multi-contact")
#: Default output folder: assets/demo of the checkout.
DEFAULT_OUT = Path(__file__).resolve().parents[1] / "assets" / "demo"


def make_demo(out_dir: Path, stride: int = 10, names=DEMO_SCENARIOS) -> list[dict]:  # noqa: ANN001
    """Run and write the demo logs; returns their outcome summaries."""
    out_dir.mkdir(parents=True, exist_ok=True)
    results = []
    for name in names:
        for suffix, strategies in (("", "all"), ("-ankle", "ankle")):
            cfg = replace(scenario(name), strategies=Strategies.parse(strategies))
            t0 = time.perf_counter()
            rec = simulation_for(cfg).run()
            path = out_dir / f"{name}{suffix}.mcap"
            frames = write_log(rec, path, stride=stride)
            s = summary(rec, outcome(rec), str(path), frames, time.perf_counter() - t0)
            print(json.dumps(s), flush=True)
            results.append(s)
    return results


def main(argv: list[str] | None = None) -> int:
    """CLI entry point."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--stride", type=int, default=10, help="write every N-th tick (10 = 100 Hz)")
    ap.add_argument("--only", nargs="*", default=list(DEMO_SCENARIOS), choices=DEMO_SCENARIOS)
    args = ap.parse_args(argv)
    make_demo(args.out, args.stride, tuple(args.only))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
