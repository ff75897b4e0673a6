"""Regenerate the bundled demo logs: ``python -m ecmp_viz.pipeline.demo [--out assets/demo]``.

Runs the paper's experiments #1, #2, #4 and #3 (``balance-push``,
``roller-board``, ``multi-contact``, ``walk-push``) with their default pushes,
once with all strategies (recovered) and once ankle-only (not recovered) —
walking: once without the step strategy — and writes each as an MCAP log
decimated to 100 Hz (``stride`` 10 ticks; the walk 50 Hz), about 0.5 MB per log:

    assets/demo/<scenario>.mcap          all strategies
    assets/demo/<scenario>-ankle.mcap    ankle strategy only
    assets/demo/walk-push-nostep.mcap    ankle, hip and height, no step adjustment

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

from ecmp_viz.pipeline.sim_log import write_log
from ecmp_viz.sim.cli import summary
from ecmp_viz.sim.metrics import outcome, walk_outcome
from ecmp_viz.sim.runner import scenario
from ecmp_viz.sim.walking import simulation_for
from ecmp_viz.wbc.qp import Strategies

DEMO_SCENARIOS = ("balance-push", "roller-board", "multi-contact", "walk-push")
#: (file suffix, strategies) per scenario; the default is all strategies and ankle only.
DEMO_VARIANTS: dict[str, tuple[tuple[str, str], ...]] = {
    # exp. #3: the step strategy's touchdown adjustment, and the same push without it
    "walk-push": (("", "all"), ("-nostep", "ankle,hip,height")),
}
_DEFAULT_VARIANTS = (("", "all"), ("-ankle", "ankle"))
#: Scenarios written at a coarser stride (× ``stride``): the 8 s walk at 50 Hz.
DEMO_STRIDE_FACTOR = {"walk-push": 2}
#: Default output folder: assets/demo of the checkout.
DEFAULT_OUT = Path(__file__).resolve().parents[2] / "assets" / "demo"


def make_demo(out_dir: Path, stride: int = 10, names=DEMO_SCENARIOS) -> list[dict]:  # noqa: ANN001
    """Run and write the demo logs; returns their outcome summaries."""
    out_dir.mkdir(parents=True, exist_ok=True)
    results = []
    for name in names:
        for suffix, strategies in DEMO_VARIANTS.get(name, _DEFAULT_VARIANTS):
            cfg = replace(scenario(name), strategies=Strategies.parse(strategies))
            t0 = time.perf_counter()
            rec = simulation_for(cfg).run()
            path = out_dir / f"{name}{suffix}.mcap"
            frames = write_log(rec, path, stride=stride * DEMO_STRIDE_FACTOR.get(name, 1))
            result = walk_outcome(rec) if cfg.walk is not None else outcome(rec)
            s = summary(rec, result, str(path), frames, time.perf_counter() - t0)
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
