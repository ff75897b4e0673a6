"""Real-time factor of the full simulation stack on one core.

Full stack per 1 ms tick: MuJoCo physics + estimator (pinocchio) + the paper's
push-recovery law (eqs. 63–74, with the ankle QP) + the whole-body QP + the
per-tick record + logging. Logging is measured both ways:

- ``live``: each tick is packed and sent to a BackgroundLogWriter child process
  during the run (its cost is in the tick, column ``record``);
- ``after``: the record is written to MCAP after the run (LogWriter in this
  process); its cost per tick is reported separately.

- ``live session``: the path of the viewer's live session when it is not
  recording (``Simulation.run(record="last")`` in chunks of 33 ms: only the
  last tick of a chunk is recorded; ``record`` is then the push bookkeeping).

Prints the median tick and its split, the real-time factor from the median
tick (robust to load from other processes) and from the wall clock, and the
physics-only baseline of the same world measured in the same process (the
ratios to it compare runs on a loaded machine).

First, the code path of a baseline commit (``--baseline``, default the commit
before the build → solve / speed work) is loaded side by side in this process
(its ``ecmp_viz`` extracted with ``git archive`` into a temporary directory and
imported under its own module objects) and the same scenario runs alternately
on both, ``--rounds`` times: per part of the tick, the median of each and the
ratio baseline / this tree.

First of all, :func:`c_floor`: the compiled calls of one tick at ``--at`` (daqp, pinocchio,
MuJoCo), each repeated alone on that tick's data: what no Python change removes.

    python benchmarks/sim_rtf.py [--seconds 3] [--scenario balance-push]
        [--baseline 72f1158] [--rounds 3] [--compare-only] [--floor-only]
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import importlib  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

#: this tree's code, not an installed copy (the editable install may point elsewhere)
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ecmp_viz.pipeline.sim_log import LiveLog, write_log  # noqa: E402
from ecmp_viz.sim.runner import Simulation, scenario  # noqa: E402


def _report(label: str, rec: dict, wall: float, seconds: float) -> float:
    timing = rec["meta"]["timing_s"]
    total = sum(timing.values())
    med = float(np.median(total))
    print(f"[{label}] {seconds:.1f} s simulated in {wall:.2f} s wall")
    print(f"  real-time factor: wall {seconds / wall:.2f}, from the median tick {1e-3 / med:.2f}")
    print(f"  median tick {med * 1e6:.0f} us (p99 {np.percentile(total, 99) * 1e6:.0f} us)")
    for name, t in timing.items():
        share = np.sum(t) / np.sum(total)
        print(f"    {name:9s} median {np.median(t) * 1e6:6.0f} us   share {share:5.1%}")
    qp = rec["qp_time_s"]
    print(
        f"    whole-body daqp median {np.median(qp) * 1e6:.0f} us, p99 "
        f"{np.percentile(qp, 99) * 1e6:.0f} us, failures {int(np.sum(rec['qp_status'] != 1))}"
    )
    return med


#: The code before the build → solve and speed work on the simulation tick.
BASELINE_COMMIT = "72f1158"
PARTS = ("estimate", "balance", "wbc", "physics", "record")


def load_baseline(commit: str, into: Path) -> Callable:
    """``simulation_for``-and-``scenario`` of ``commit``'s ecmp_viz, loaded beside ours.

    The commit's ``ecmp_viz`` is extracted into ``into``; its modules are imported
    with ``into`` first on the path and then taken out of ``sys.modules`` again, so
    both versions live in this process, each with its own module objects.
    """
    repo = Path(__file__).resolve().parents[1]
    tar = subprocess.run(
        ["git", "-C", str(repo), "archive", commit, "ecmp_viz"], check=True, capture_output=True
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=tar, check=True)
    ours = {k: m for k, m in sys.modules.items() if k == "ecmp_viz" or k.startswith("ecmp_viz.")}
    for k in ours:
        del sys.modules[k]
    sys.path.insert(0, str(into))
    try:
        runner = importlib.import_module("ecmp_viz.sim.runner")
        walking = importlib.import_module("ecmp_viz.sim.walking")
        if not str(runner.__file__).startswith(str(into)):
            raise RuntimeError(f"baseline import came from {runner.__file__}")
    finally:
        sys.path.remove(str(into))
        for k in [k for k in sys.modules if k == "ecmp_viz" or k.startswith("ecmp_viz.")]:
            del sys.modules[k]
        sys.modules.update(ours)
    return lambda name, **kw: walking.simulation_for(runner.scenario(name, **kw))


def _ours(name: str, **kw: object) -> Simulation:
    from ecmp_viz.sim.walking import simulation_for

    return simulation_for(scenario(name, **kw))


def compare_with_baseline(name: str, seconds: float, commit: str, rounds: int) -> None:
    """Alternate runs of the baseline and this tree; per-part medians and ratios."""
    with tempfile.TemporaryDirectory() as tmp:
        base = load_baseline(commit, Path(tmp))
        times: dict[str, list[np.ndarray]] = {"baseline": [], "this tree": []}
        cpu: dict[str, list[float]] = {"baseline": [], "this tree": []}
        for _ in range(rounds):
            for label, make in (("baseline", base), ("this tree", _ours)):
                sim = make(name)
                c0 = time.process_time()
                rec = sim.run(seconds)
                ticks = len(rec["time_ns"])
                cpu[label].append((time.process_time() - c0) / ticks)
                t = rec["meta"]["timing_s"]
                times[label].append(np.column_stack([t[p] for p in PARTS]))
    import ecmp_viz

    print(f"[{name}, {seconds:g} s x {rounds} rounds, alternating] baseline = {commit}")
    print(f"    this tree: {Path(ecmp_viz.__file__).parent}")
    med = {k: np.median(np.vstack(v), axis=0) for k, v in times.items()}
    print(f"    {'part':9s} {'baseline':>9s} {'this tree':>10s} {'ratio':>6s}")
    for i, p in enumerate(PARTS):
        b, o = med["baseline"][i], med["this tree"][i]
        print(f"    {p:9s} {b * 1e6:7.0f} us {o * 1e6:8.0f} us {b / o:5.2f}x")
    # the sum of the parts' medians: on a loaded machine most whole ticks may contain a
    # preemption, so the median tick itself is not robust, each part's median is
    b, o = float(med["baseline"].sum()), float(med["this tree"].sum())
    print(f"    {'sum':9s} {b * 1e6:7.0f} us {o * 1e6:8.0f} us {b / o:5.2f}x")
    print(f"    RTF from the summed medians: baseline {1e-3 / b:.2f}, this tree {1e-3 / o:.2f}")
    cb, co = float(np.median(cpu["baseline"])), float(np.median(cpu["this tree"]))
    print(
        f"    CPU time per tick (process_time / ticks, median of rounds; robust to being"
        f" preempted): baseline {cb * 1e6:.0f} us, this tree {co * 1e6:.0f} us, {cb / co:.2f}x"
    )
    print("    (physics is the same code in both: its ratio shows the noise of the machine)")


def _parts_at_state(sim, at_s: float) -> dict[str, Callable[[], object]]:  # noqa: ANN001
    """The tick's parts as calls on one fixed state (``at_s`` into the scenario)."""
    if hasattr(sim, "controller"):
        return _controller_parts_at_state(sim, at_s)
    # the baseline tree (72f1158): balance law and QP inside the Simulation
    sim.run(at_s)
    d = sim.d
    q, v = sim.smap.to_pinocchio(d)
    est = sim.estimate(q, v)
    bal = sim._command(est)
    motion = sim._support_motion(est)
    contacts = sim.contacts(est)
    cmd = sim._wbc_command(bal, motion, est)
    res = sim.wbc.solve(cmd, contacts, sim.config.strategies)
    reading = sim.meter.read(d)
    # the Recorder of the sim's own tree (module names are the same in both trees)
    rec = type(sim).run.__globals__["Recorder"](4, sim.robot)
    push = (np.zeros(3), np.zeros(3))
    return {
        "estimate": lambda: sim.estimate(*sim.smap.to_pinocchio(d)),
        "balance": lambda: sim._command(est),
        "wbc": lambda: sim.wbc.solve(cmd, contacts, sim.config.strategies),
        "record": lambda: rec.put(1, 0.5, q, v, est, bal, res, push, reading, sim),
    }


def _controller_parts_at_state(sim, at_s: float) -> dict[str, Callable[[], object]]:  # noqa: ANN001
    """The same four parts for the MuJoCo-free controller (ecmp_viz.control.controller)."""
    from ecmp_viz.control.state import Reference
    from ecmp_viz.sim.bridge import measurement
    from ecmp_viz.sim.record import Recorder
    from ecmp_viz.wbc.qp import WbcCommand

    sim.run(at_s)
    ctl, d = sim.controller, sim.d
    m = measurement(sim.smap, d, sim._support(), sim.last_reading)
    est = ctl.estimate(m)
    tasks = ctl.active_tasks()
    ref = Reference(ctl.dcm_desired, ctl.ecmp_desired, ctl.R_base_ref, ctl.b, ctl.robot.mass)
    world = ctl.world_contacts(est.soles, tasks)
    bal = ctl.law(est, ref, world, None)
    motion = ctl._support_motion(est, m.support)
    cmd = WbcCommand(bal.f_cmd, bal.tau_c_cmd, ctl.q_ref, contact_motion=motion)
    _, tick = ctl.step(m, at_s)
    reading = sim.meter.read(d)
    rec = Recorder(4, sim.robot, sim.setup.sole_init)
    push = (np.zeros(3), np.zeros(3))
    return {
        "estimate": lambda: ctl.estimate(measurement(sim.smap, d, sim._support(), reading)),
        "balance": lambda: ctl.law(est, ref, ctl.world_contacts(est.soles, tasks), None),
        "wbc": lambda: ctl.wbc.solve(cmd, tasks, sim.config.strategies),
        "record": lambda: rec.put(1, tick, push, reading),
    }


def compare_parts_at_state(name: str, at_s: float, commit: str, blocks: int = 300) -> None:
    """Each part called on the same state in both trees, interleaved; min over blocks of
    5 calls (short blocks: on a loaded machine a preempted block is never the minimum):
    the load-robust figure."""
    with tempfile.TemporaryDirectory() as tmp:
        base = load_baseline(commit, Path(tmp))
        calls = {
            "baseline": _parts_at_state(base(name), at_s),
            "this tree": _parts_at_state(_ours(name), at_s),
        }
        best = {k: dict.fromkeys(PARTS[:3] + ("record",), np.inf) for k in calls}
        for _ in range(blocks):
            for label, parts in calls.items():
                for part, fn in parts.items():
                    t0 = time.perf_counter()
                    for _ in range(5):
                        fn()
                    best[label][part] = min(best[label][part], (time.perf_counter() - t0) / 5)
    print(f"[{name} at t = {at_s:g} s, each part on one state, min of {blocks} blocks x 5 calls]")
    tb = to = 0.0
    for part in best["baseline"]:
        b, o = best["baseline"][part], best["this tree"][part]
        tb, to = tb + b, to + o
        print(f"    {part:9s} {b * 1e6:7.1f} us {o * 1e6:8.1f} us {b / o:5.2f}x")
    print(
        f"    {'sum':9s} {tb * 1e6:7.1f} us {to * 1e6:8.1f} us {tb / to:5.2f}x  (+ physics, same code)"
    )
    print("    (record: Recorder.put only; the tick's record part also reads the contacts)")


def _best_us(fn: Callable[[], object], n: int = 200, rounds: int = 7) -> float:
    """The minimum over ``rounds`` of the mean of ``n`` calls [us] (load-robust)."""
    best = np.inf
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return float(best) * 1e6


def c_floor(name: str, at_s: float) -> float:
    """The compiled calls of one tick at ``at_s`` into the scenario, each repeated alone on
    that tick's data: the daqp solves (whole-body QP one-shot; the ankle / realisation QPs
    as their persistent models are updated), pinocchio's dynamics and frame calls, MuJoCo's
    step and contact forces. What no Python change of the tick can remove; prints it and
    returns the sum [us]."""
    import daqp
    import pinocchio as pin

    from ecmp_viz.control import ankle_qp
    from ecmp_viz.wbc import qp as wbc_qp

    sim = _ours(name)
    sim.run(at_s)
    wbc_probs: list[tuple[np.ndarray, ...]] = []
    ankle: list[tuple[dict[str, np.ndarray], tuple[np.ndarray, ...]]] = []
    solve_problem, solve_layout = (
        wbc_qp.WholeBodyController.solve_problem,
        ankle_qp.AnkleQp._solve_layout,
    )

    def spy_wbc(self, prob, build_time_s=0.0):  # noqa: ANN001, ANN202
        wbc_probs.append(
            tuple(np.array(a) for a in (prob.H, prob.f, prob.A, prob.bu, prob.bl, prob.sense))
        )
        return solve_problem(self, prob, build_time_s)

    def spy_ankle(self, lay, soft, fu, rhs, p):  # noqa: ANN001, ANN202
        out = solve_layout(self, lay, soft, fu, rhs, p)  # the arrays as the model was given them
        data = {"H": lay.H, "f": lay.f, "A": lay.A, "bupper": lay.bu, "blower": lay.bl}
        keys = ("A", "bupper", "blower") if lay is self._check else tuple(data)
        setup = tuple(np.array(a) for a in (lay.H, lay.f, lay.A, lay.bu, lay.bl, lay.sense))
        ankle.append(({k: np.array(data[k]) for k in keys}, setup))
        return out

    wbc_qp.WholeBodyController.solve_problem = spy_wbc  # type: ignore[method-assign]
    ankle_qp.AnkleQp._solve_layout = spy_ankle  # type: ignore[method-assign]
    try:
        sim.run(0.001)
    finally:
        wbc_qp.WholeBodyController.solve_problem = solve_problem  # type: ignore[method-assign]
        ankle_qp.AnkleQp._solve_layout = solve_layout  # type: ignore[method-assign]
    parts: dict[str, float] = {}
    parts["daqp, whole-body QP (daqp.solve)"] = sum(
        _best_us(lambda P=P: daqp.solve(*P)) for P in wbc_probs
    )

    def model_call(upd: dict[str, np.ndarray], setup: tuple[np.ndarray, ...]):  # noqa: ANN202
        m = daqp.Model()
        m.setup(*setup)
        return lambda: (m.update(**upd), m.solve())

    parts[f"daqp, ankle + realisation QPs ({len(ankle)} update + solve)"] = sum(
        _best_us(model_call(u, s)) for u, s in ankle
    )
    wbc = sim.controller.wbc
    model, data = wbc.model, wbc.data
    q, v = sim.smap.to_pinocchio(sim.d)
    fids = [wbc.robot.frame_id(s) for s in ("left_sole", "right_sole")]
    lwa = pin.LOCAL_WORLD_ALIGNED

    def pinocchio_calls() -> None:
        pin.computeAllTerms(model, data, q, v)
        pin.updateFramePlacements(model, data)
        for fid in fids:
            pin.getFrameJacobian(model, data, fid, lwa)
            pin.getFrameClassicalAcceleration(model, data, fid, lwa)
        pin.difference(model, q, q)

    parts["pinocchio (computeAllTerms, frames, 2 Jacobians + drifts)"] = _best_us(pinocchio_calls)
    m, d = sim.m, sim.d
    d2 = mujoco.MjData(m)
    copy = _best_us(lambda: mujoco.mj_copyData(d2, m, d))
    parts["MuJoCo mj_step"] = (
        _best_us(lambda: (mujoco.mj_copyData(d2, m, d), mujoco.mj_step(m, d2))) - copy
    )
    parts["MuJoCo mj_rnePostConstraint (measured wrenches)"] = _best_us(
        lambda: mujoco.mj_rnePostConstraint(m, d)
    )
    print(f"[{name} at t = {at_s:g} s: the compiled calls of one tick, each alone, min of rounds]")
    for k, us in parts.items():
        print(f"    {k:62s} {us:6.1f} us")
    total = sum(parts.values())
    print(f"    {'sum (no Python change removes it)':62s} {total:6.1f} us")
    return total


def main() -> None:
    """Measure and print."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--scenario", default="balance-push")
    ap.add_argument("--baseline", default=BASELINE_COMMIT, help="commit to compare with")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--at", type=float, default=0.55, help="state of the per-part comparison [s]")
    ap.add_argument("--compare-only", action="store_true", help="only the baseline comparison")
    ap.add_argument("--floor-only", action="store_true", help="only the compiled floor")
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    n = int(args.seconds * 1000)
    c_floor(args.scenario, args.at)
    if args.floor_only:
        return
    compare_parts_at_state(args.scenario, args.at, args.baseline)
    compare_with_baseline(args.scenario, args.seconds, args.baseline, args.rounds)
    if args.compare_only:
        return

    base = Simulation(scenario(args.scenario, push=None))
    ticks = np.empty(n)
    for k in range(n):
        t0 = time.perf_counter()
        mujoco.mj_step(base.m, base.d)
        ticks[k] = time.perf_counter() - t0
    physics_only = float(np.median(ticks))

    with tempfile.TemporaryDirectory() as tmp:
        # 1. logging after the run
        sim = Simulation(scenario(args.scenario))
        t0 = time.perf_counter()
        rec = sim.run(args.seconds)
        wall = time.perf_counter() - t0
        med_after = _report("no log in the loop", rec, wall, args.seconds)
        t0 = time.perf_counter()
        frames = write_log(rec, Path(tmp) / "after.mcap")
        w_after = time.perf_counter() - t0
        size = (Path(tmp) / "after.mcap").stat().st_size
        print(
            f"  write after the run: {w_after:.2f} s for {frames} frames = "
            f"{w_after / frames * 1e6:.0f} us/frame, {size / frames:.0f} B/frame"
        )
        rtf_after = args.seconds / (med_after * n + w_after)
        print(f"  full stack incl. writing after: RTF {rtf_after:.2f} (median tick + write/frame)")

        # 2. live logging through the background writer
        sim = Simulation(scenario(args.scenario))
        live = LiveLog(sim, Path(tmp) / "live.mcap")
        t0 = time.perf_counter()
        rec = sim.run(args.seconds, tick_hook=live)
        live.finish()
        wall = time.perf_counter() - t0
        med_live = _report("live BackgroundLogWriter", rec, wall, args.seconds)
        print(f"  full stack with live logging: RTF from the median tick {1e-3 / med_live:.2f}")

    # 3. the live session's path: 33 ms chunks, only each chunk's last tick recorded
    sim = Simulation(scenario(args.scenario))
    chunks, chunk_s = [], 1.0 / 30.0
    t0 = time.perf_counter()
    while sim.d.time < args.seconds - 1e-9:
        chunks.append(sim.run(min(chunk_s, args.seconds - sim.d.time), record="last"))
    wall = time.perf_counter() - t0
    timing = {
        k: np.concatenate([c["meta"]["timing_s"][k] for c in chunks])
        for k in chunks[0]["meta"]["timing_s"]
    }
    qp = {
        "qp_time_s": np.concatenate([c["qp_time_s"] for c in chunks]),
        "qp_status": np.concatenate([c["qp_status"] for c in chunks]),
    }
    med_chunks = _report(
        "live session (record='last')", {"meta": {"timing_s": timing}, **qp}, wall, args.seconds
    )
    print("  (daqp figures: last tick of each chunk only)")
    print(
        f"physics-only baseline: median {physics_only * 1e6:.0f} us/step; full tick / baseline ="
        f" {med_after / physics_only:.1f}x (no log), {med_chunks / physics_only:.1f}x (live session)"
    )


if __name__ == "__main__":
    main()
