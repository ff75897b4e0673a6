"""Benchmark of the push-recovery law (issue 3): ankle QP and whole law per tick.

Double support, all contact constraints, a smooth push-like trajectory of the
DCM error (nominal → ankle-saturated → hip/height and back), a commanded
torque about the CoM and a varying vertical eCMP. Prints, measured in the
same process: the hot-path ankle QP (DAQP) and the cvxpy + Clarabel
reference (median / p95 per tick, their ratio), the whole law per tick,
failures and fallbacks, and the largest hot-vs-reference difference.

    python benchmarks/recovery.py [--ticks 3000] [--ref-ticks 150]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this tree's code

from ecmp_viz.control.ankle_qp import AnkleQp, orthogonal_direction  # noqa: E402
from ecmp_viz.control.ankle_qp_reference import solve_reference  # noqa: E402
from ecmp_viz.control.recovery import RecoveryGains, RecoveryLaw, nominal_ecmp_xy  # noqa: E402
from ecmp_viz.geometry.contacts import SurfaceContact  # noqa: E402
from ecmp_viz.spatial import rotation_from_rpy  # noqa: E402

MASS = 79.2
B = math.sqrt(0.9 / 9.81)


def contacts() -> tuple[SurfaceContact, ...]:
    return (
        SurfaceContact("left", [0.0, 0.1, 0.0], rotation_from_rpy(0, 0, 0.05), 0.095, 0.0475, 0.4),
        SurfaceContact(
            "right", [0.0, -0.1, 0.0], rotation_from_rpy(0, 0, -0.05), 0.095, 0.0475, 0.4
        ),
    )


def ticks(n: int, seed: int = 0):
    """(com, dcm, dcm_desired, ecmp_desired, tau_c, e_z) per 1 ms tick."""
    rng = np.random.default_rng(seed)
    for i in range(n):
        t = i * 1e-3
        phase = (t % 1.5) / 1.5  # a push every 1.5 s, decaying error
        direction = 2 * np.pi * math.floor(t / 1.5) * 0.37 + 0.3 * math.sin(3 * t)
        mag = 0.25 * math.sin(math.pi * phase) ** 2
        dxi = mag * np.array([math.cos(direction), math.sin(direction), 0.0])
        com = np.array([0.01 * math.sin(t), 0.005 * math.cos(2 * t), 0.9])
        e_d = np.array([com[0], com[1], 0.0])
        xi_d = e_d + [0.0, 0.0, 0.9]
        tau = np.array([2 * math.sin(5 * t), 2 * math.cos(4 * t), 0.5]) + rng.normal(0, 0.05, 3)
        yield com, xi_d + dxi, xi_d, e_d, tau, -0.03 * mag


def stats(us: np.ndarray) -> str:
    return f"median {np.median(us):7.1f} µs   p95 {np.percentile(us, 95):7.1f} µs"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=3000)
    ap.add_argument("--ref-ticks", type=int, default=150)
    args = ap.parse_args()
    cs = contacts()
    gains = RecoveryGains(k_nom_per_s=4.0, k_hhv_per_s=1.0)
    data = list(ticks(args.ticks))

    # 1. hot-path ankle QP
    qp = AnkleQp(cs)
    hot_us, hot_res = [], []
    for com, xi, xi_d, e_d, tau, e_z in data:
        dxi = xi - xi_d
        e_nom = nominal_ecmp_xy(e_d[:2], dxi[:2], B, gains.k_nom_per_s)
        d = orthogonal_direction(dxi[:2])
        t0 = time.perf_counter()
        r = qp.solve(com, B, MASS, e_nom, e_d[:2], d, e_z, tau)
        hot_us.append((time.perf_counter() - t0) * 1e6)
        hot_res.append(r)
    hot_us = np.array(hot_us)

    # 2. cvxpy + Clarabel reference on a subsample of the same ticks
    idx = np.linspace(0, len(data) - 1, args.ref_ticks).astype(int)
    ref_us, diffs, ref_fail = [], [], 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for i in idx:
            com, xi, xi_d, e_d, tau, e_z = data[i]
            dxi = xi - xi_d
            e_nom = nominal_ecmp_xy(e_d[:2], dxi[:2], B, gains.k_nom_per_s)
            d = orthogonal_direction(dxi[:2])
            t0 = time.perf_counter()
            r = solve_reference(cs, com, B, MASS, e_nom, e_d[:2], d, e_z, tau)
            ref_us.append((time.perf_counter() - t0) * 1e6)
            if not r.ok:
                ref_fail += 1
            elif hot_res[i].ok:
                diffs.append(float(np.abs(r.e_ankle_xy - hot_res[i].e_ankle_xy).max()))
    ref_us = np.array(ref_us)

    # 3. the whole law (eq. 63 → QP → eqs. 67, 68, 72, 74 → eq. 16)
    law = RecoveryLaw.for_contacts(cs, gains)
    law_us, phases, fallbacks = [], {}, 0
    for com, xi, xi_d, e_d, tau, e_z in data:
        t0 = time.perf_counter()
        cmd = law.step(com, B, MASS, xi, xi_d, e_d, tau, e_z_cmd_m=e_z)
        law_us.append((time.perf_counter() - t0) * 1e6)
        phases[cmd.phase] = phases.get(cmd.phase, 0) + 1
        fallbacks += cmd.fallback
    law_us = np.array(law_us)

    print(f"ticks: {len(data)} (reference on {len(idx)}), double support, all constraints")
    print(f"ankle QP hot path (DAQP)      : {stats(hot_us)}")
    print(f"ankle QP reference (cvxpy)    : {stats(ref_us)}")
    print(f"  ratio reference / hot       : median {np.median(ref_us) / np.median(hot_us):6.1f}x")
    print(f"whole law per tick            : {stats(law_us)}")
    print(f"  ratio law / hot QP          : median {np.median(law_us) / np.median(hot_us):6.2f}x")
    print(
        f"hot QP failures {qp.failures}/{qp.solves}, residual-layout solves {qp.residual_solves}, "
        f"nominal checks {qp.nominal_checks}; reference failures {ref_fail}/{len(idx)}; "
        f"law fallbacks {fallbacks}"
    )
    print(f"max |e_ankle hot − reference| = {max(diffs) if diffs else float('nan'):.2e} m")
    print(f"phases: {phases}")
    print("targets: ankle QP ≤ 200 µs median, whole law ≤ 300 µs median")


if __name__ == "__main__":
    main()
