"""Per-tick state and command of the team's reference runs, for bit-identity checks.

Runs the five scenarios (balance-push, roller-board, multi-contact, walk-push,
stand-step), the walking run (walk-in-place) and the stand-in law (stand,
``balance_law="standin"``), shortened (pushes moved so that they still act),
and writes every per-tick record array (state: q, v, CoM, DCM, sole poses,
measured wrenches, ...; command: e_cmd, f_cmd, τ_c_cmd, joint torques, the QP
wrenches, gait fields) to one ``.npz`` per run, plus a sha256 per array.

Compare two code versions (e.g. a branch against its base commit checked out in a
second worktree) by running this script under each and then ``--compare``:

    PYTHONPATH=/work/wt/base-arch python benchmarks/sim_digest.py --out /tmp/d-base
    PYTHONPATH=. python benchmarks/sim_digest.py --out /tmp/d-new
    python benchmarks/sim_digest.py --compare /tmp/d-base /tmp/d-new

``--compare`` checks every array the base wrote bit for bit (``np.array_equal``
on the raw bytes, NaN = NaN) and lists arrays only one side has. Wall-clock
fields (``qp_time_s``, ``meta["timing_s"]``) are left out. Uses only the runner API common to both versions:
``scenario`` and ``simulation_for(config).run()``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import hashlib  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

#: This tree's code, not an installed copy (a baseline tree runs its own copy of this script).
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

#: (run name, scenario, overrides as (field, value) built lazily, duration [s]).
RUNS: tuple[tuple[str, str, dict[str, Any], float], ...] = (
    ("balance-push", "balance-push", {}, 1.3),
    ("roller-board", "roller-board", {}, 0.9),
    ("multi-contact", "multi-contact", {}, 0.9),
    # walk-push: the paper's push moved from 4.9 s into the second swing (left stance)
    ("walk-push", "walk-push", {"push": (100.0, 180.0, 0.507, 2.3)}, 3.2),
    ("stand-step", "stand-step", {}, 1.8),
    ("walk-in-place", "walk-in-place", {}, 2.0),
    ("standin", "stand", {"balance_law": "standin", "push": (150.0, 90.0, 0.2, 0.1)}, 0.6),
    # the push sweep's pattern: snapshot in the first swing, two pushed trials restored
    # from it (the second one is recorded: it inherits what restore does not reset)
    ("walk-restore", "walk-in-place", {}, 0.0),
    # the viewer's live session: chunks, a push, other strategies and μ between chunks
    ("live-stand", "stand", {}, 0.0),
    ("live-walk", "walk-in-place", {}, 0.0),
)


def _live_session(name: str) -> dict:
    from ecmp_viz.sim.live import LiveSession
    from ecmp_viz.wbc.qp import Strategies

    s = LiveSession(name)
    s.advance(0.2)  # not recorded: last-tick chunks
    s.start_recording()
    for k in range(30):
        if k == 2:
            s.push(250.0, 45.0, 0.1)
        if k == 12:
            s.set_strategies(Strategies.parse("ankle,hip,step"))
        if k == 20:
            s.set_mu(0.3)
        s.advance(0.033)
    rec = s.stop_recording()
    if rec is None:
        raise RuntimeError("the live session recorded nothing")
    return rec


def _restored_trials(sim, cfg, push_cls):  # noqa: ANN001, ANN202
    sim.run(1.1)
    snap = sim.snapshot()
    rec = None
    for peak, direction in ((60.0, 90.0), (90.0, 0.0)):
        sim.config = replace(cfg, push=push_cls(peak, direction, 0.1, 1.15))
        sim.restore(snap)
        rec = sim.run(0.5)
    return rec


#: Not compared: wall-clock times (``qp_time_s``, ``meta["timing_s"]``), and the
#: non-array entries (written separately).
_SKIP = ("meta", "touched_bodies", "qp_time_s")


def _simulation_for():  # noqa: ANN202 - the two code versions differ in where it lives
    try:
        from ecmp_viz.sim.walking import simulation_for
    except ImportError:  # pragma: no cover - a version without sim/walking.py
        from ecmp_viz.sim.runner import simulation_for  # type: ignore[no-redef]
    return simulation_for


def run_all(out: Path, only: list[str] | None) -> None:
    """Run each of :data:`RUNS` and write ``<name>.npz`` and ``digest.json`` to ``out``."""
    import ecmp_viz
    from ecmp_viz.sim.runner import scenario
    from ecmp_viz.sim.world import Push

    simulation_for = _simulation_for()
    out.mkdir(parents=True, exist_ok=True)
    digest: dict[str, dict[str, str]] = {}
    print(f"code: {ecmp_viz.__file__}", flush=True)
    for name, scen, over, seconds in RUNS:
        if only and name not in only:
            continue
        kw = dict(over)
        if "push" in kw:
            kw["push"] = Push(*kw["push"])
        cfg = replace(scenario(scen), **kw)
        if name == "walk-restore":
            rec = _restored_trials(simulation_for(cfg), cfg, Push)
        elif name.startswith("live-"):
            rec = _live_session(scen)
        else:
            rec = simulation_for(cfg).run(seconds)
        arrays = {k: np.asarray(v) for k, v in rec.items() if k not in _SKIP}
        meta = {k: v for k, v in rec["meta"].items() if k != "timing_s"}
        arrays["meta_json"] = np.frombuffer(json.dumps(meta, sort_keys=True).encode(), np.uint8)
        arrays["touched_bodies"] = np.array(sorted(rec["touched_bodies"]), dtype=str)
        np.savez(out / f"{name}.npz", **arrays)  # type: ignore[arg-type]
        digest[name] = {
            k: hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()
            for k, a in sorted(arrays.items())
        }
        print(f"{name}: {len(rec['time_ns'])} ticks, {len(arrays)} arrays", flush=True)
    (out / "digest.json").write_text(json.dumps(digest, indent=1, sort_keys=True))


def compare(base: Path, new: Path) -> int:
    """0 when every array of ``base`` is bit-identical in ``new``; prints the differences."""
    bad = 0
    for f in sorted(base.glob("*.npz")):
        a, b = np.load(f), np.load(new / f.name)
        same = 0
        keys = [k for k in a.files if k not in _SKIP]
        for k in keys:
            if k not in b.files:
                print(f"{f.stem}: {k} missing in new")
                bad += 1
                continue
            x, y = a[k], b[k]
            if x.dtype != y.dtype or x.shape != y.shape or x.tobytes() != y.tobytes():
                diff = ""
                if x.shape == y.shape and x.dtype.kind == "f":
                    d = np.abs(x - y)
                    rows = np.flatnonzero(np.any((d > 0).reshape(len(d), -1), axis=1))
                    diff = (
                        f", max |Δ| {np.nanmax(d):.3g}, first tick {rows[0] if rows.size else '-'}"
                    )
                print(f"{f.stem}: {k} differs ({x.dtype}{x.shape} vs {y.dtype}{y.shape}{diff})")
                bad += 1
            else:
                same += 1
        extra = sorted(set(b.files) - set(a.files))
        n = len(a["time_ns"])
        print(
            f"{f.stem}: {n} ticks, {same}/{len(keys)} arrays bit-identical"
            + (f"; only in new: {', '.join(extra)}" if extra else "")
        )
    print("BIT-IDENTICAL" if bad == 0 else f"{bad} arrays differ")
    return 0 if bad == 0 else 1


def main(argv: list[str] | None = None) -> int:
    """CLI: ``--out DIR`` runs, ``--compare BASE NEW`` compares."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path)
    p.add_argument("--only", nargs="*")
    p.add_argument("--compare", nargs=2, type=Path, metavar=("BASE", "NEW"))
    a = p.parse_args(argv)
    if a.compare:
        return compare(*a.compare)
    if a.out is None:
        p.error("--out or --compare required")
    run_all(a.out, a.only)
    return 0


if __name__ == "__main__":
    sys.exit(main())
