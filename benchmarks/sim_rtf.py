"""Real-time factor of the simulation stack on one core.

Runs the ``stand`` scenario with a push (physics + estimator + stand-in balance
law + whole-body QP + per-tick record, the logging placeholder) and prints the
median tick time, its split, the real-time factor, and the ratio to a physics-
only baseline measured in the same process.

    python benchmarks/sim_rtf.py [--seconds 3] [--scenario balance-push]
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from ecmp_viz.sim.runner import Simulation, scenario  # noqa: E402
from ecmp_viz.sim.world import Push  # noqa: E402


def main() -> None:
    """Measure and print."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--scenario", default="balance-push")
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})

    # baseline: physics only, same world, zero torques
    base = Simulation(scenario(args.scenario, push=None))
    n = int(args.seconds * 1000)
    ticks = np.empty(n)
    for k in range(n):
        t0 = time.perf_counter()
        mujoco.mj_step(base.m, base.d)
        ticks[k] = time.perf_counter() - t0
    physics_only = float(np.median(ticks))

    sim = Simulation(scenario(args.scenario))
    if sim.config.push is None:
        sim = Simulation(scenario(args.scenario, push=Push(150.0, 180.0, 0.2, 0.5)))
    t0 = time.perf_counter()
    rec = sim.run(args.seconds)
    wall = time.perf_counter() - t0
    timing = rec["meta"]["timing_s"]
    total = sum(timing.values())
    qp = rec["qp_time_s"]
    print(f"scenario {args.scenario}: {args.seconds:.1f} s simulated in {wall:.2f} s wall")
    print(f"real-time factor (simulated / wall): {args.seconds / wall:.2f}")
    print(f"real-time factor from the median tick (load-robust): {1e-3 / np.median(total):.2f}")
    print(
        f"median tick: {np.median(total) * 1e6:.0f} us   (p99 {np.percentile(total, 99) * 1e6:.0f} us)"
    )
    for name, t in timing.items():
        share = np.sum(t) / np.sum(total)
        print(f"  {name:9s} median {np.median(t) * 1e6:6.0f} us   share {share:5.1%}")
    print(
        f"  of which daqp: median {np.median(qp) * 1e6:.0f} us, p99 {np.percentile(qp, 99) * 1e6:.0f} us,"
        f" failures {int(np.sum(rec['qp_status'] != 1))}"
    )
    print(
        f"physics-only baseline: median {physics_only * 1e6:.0f} us/step;"
        f" full tick / baseline = {np.median(total) / physics_only:.1f}x"
    )
    print("not included: the push-recovery law (ecmp_viz.control) and the MCAP writer")


if __name__ == "__main__":
    main()
