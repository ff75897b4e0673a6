"""Batch-analysis benchmark: logs/minute for many short logs, local pool vs Ray, per-task cost.

On N synthetic logs (default 100 logs of 1 s at 1 kHz, sets at 50 Hz = 50
analysed frames each) measures:

* the per-task cost: ``run_job`` in this process on a few logs (what one
  core spends on one log; the number to size a cluster with);
* the local executor (process pool over all cores): wall time, logs/minute;
* the Ray executor on a local Ray runtime with as many CPUs: the runtime's
  start-up time, then the batch's wall time and logs/minute, and Ray's
  per-task overhead from a batch of empty tasks;
* a rerun on complete results (the resume check only).

Local and Ray batches alternate over ``--rounds`` rounds (medians reported),
each Ray round starting and stopping its own runtime.

The machine's 1-minute load average is recorded around each batch: on a
shared machine other processes' load changes the figures (a load above the
core count slows every executor alike, but not equally over time).

Sizing: a cluster of C cores analyses about ``60 * C / per_task_s`` logs per
minute at these log sizes (the task is one log, single-threaded); the
benchmark prints that line for this machine's per-task cost.

Run: ``python benchmarks/batch.py [--logs 100] [--ticks 1000] [--rate 50] [--rounds 3]
[--quick] [--no-ray]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from ecmp_viz.pipeline.batch import LogJob, analyze_many, run_job
from loaders.writer import LogWriter

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the synthetic-log fixture
from synthetic import synthetic_meta, synthetic_tick  # noqa: E402


def write_logs(d: Path, n: int, ticks: int) -> list[Path]:
    """n synthetic logs (two policies, seeds 0..), the same ticks in each."""
    recs = [synthetic_tick(i) for i in range(ticks)]
    out = []
    for k in range(n):
        p = d / f"rollout_{k:04d}.mcap"
        with LogWriter(p, synthetic_meta(policy=f"policy_{k % 2}", seed=k)) as w:
            for i, tk in enumerate(recs):
                w.write_tick(i * 1_000_000, **tk)
        out.append(p)
    return out


def per_task_cost(paths: list[Path], out: Path, rate: float, n: int) -> dict[str, float]:
    """Seconds per log of run_job in this process (first call excluded: imports, caches)."""
    run_job(LogJob(str(paths[0]), str(out / "warm"), "warm", rate))
    ts = []
    for p in paths[1 : n + 1]:
        t0 = time.perf_counter()
        row = run_job(LogJob(str(p), str(out / p.stem), p.stem, rate))
        ts.append(time.perf_counter() - t0)
        assert row["status"] == "ok", row["error"]
    return {"median_s": statistics.median(ts), "min_s": min(ts), "max_s": max(ts), "n": len(ts)}


def timed_batch(paths: list[Path], out: Path, rate: float, **kw: Any) -> dict[str, Any]:
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    res = analyze_many(paths, out, rate_hz=rate, progress=False, **kw)
    wall = time.perf_counter() - t0
    assert res.failed == 0, [r["error"] for r in res.rows if r["status"] != "ok"][:3]
    return {
        "wall_s": wall,
        "logs_per_min": 60.0 * len(paths) / wall,
        "computed": res.computed,
        "skipped": res.skipped,
        "load_avg_1min_before_after": [round(load0, 2), round(os.getloadavg()[0], 2)],
    }


def _noop(i: int) -> int:
    return i


def bench_ray(paths: list[Path], out: Path, rate: float, cpus: int) -> dict[str, Any]:
    """One Ray round: start a local runtime, time empty tasks, then the batch; shut down."""
    import ray

    t0 = time.perf_counter()
    ray.init(num_cpus=cpus, include_dashboard=False, log_to_driver=False)
    startup = time.perf_counter() - t0
    try:
        noop = ray.remote(num_cpus=1)(_noop)
        ray.get([noop.remote(i) for i in range(2 * cpus)])  # start the workers
        m = 400
        t0 = time.perf_counter()
        ray.get([noop.remote(i) for i in range(m)])
        per_empty = (time.perf_counter() - t0) / m
        batch = timed_batch(paths, out, rate, executor="ray")
    finally:
        ray.shutdown()
    return {"startup_s": startup, "empty_task_ms": per_empty * 1e3, **batch}


def _median_run(runs: list[dict[str, Any]], n: int) -> dict[str, Any]:
    wall = statistics.median(r["wall_s"] for r in runs)
    out = {"median_wall_s": wall, "logs_per_min": 60.0 * n / wall, "runs": runs}
    for k in ("startup_s", "empty_task_ms"):
        if k in runs[0]:
            out[f"median_{k}"] = statistics.median(r[k] for r in runs)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", type=int, default=100)
    ap.add_argument("--ticks", type=int, default=1000, help="ticks per log (1 kHz)")
    ap.add_argument("--rate", type=float, default=50.0, help="set computations [Hz]")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--rounds", type=int, default=3, help="alternating local/Ray rounds")
    ap.add_argument("--quick", action="store_true", help="12 logs of 300 ticks, 1 round")
    ap.add_argument("--no-ray", action="store_true")
    a = ap.parse_args()
    if a.quick:
        a.logs, a.ticks, a.rounds = 12, 300, 1
    res: dict[str, Any] = {
        "logs": a.logs,
        "ticks_per_log": a.ticks,
        "set_rate_hz": a.rate,
        "cores": os.cpu_count(),
        "workers": a.workers,
        "rounds": a.rounds,
    }
    use_ray = not a.no_ray
    if use_ray:
        try:
            import ray  # noqa: F401
        except ImportError:
            res["ray"], use_ray = "ray not installed", False
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        (d / "logs").mkdir()
        t0 = time.perf_counter()
        paths = write_logs(d / "logs", a.logs, a.ticks)
        res["write_logs_s"] = time.perf_counter() - t0
        task = per_task_cost(paths, d / "serial", a.rate, min(5, a.logs - 1))
        res["per_task"] = task
        print(f"per-task cost (1 core, in process): {task['median_s']:.3f} s/log", file=sys.stderr)
        local, rays = [], []
        # Alternate the executors so that a drifting machine load hits both alike.
        for k in range(a.rounds):
            local.append(timed_batch(paths, d / f"local{k}", a.rate, workers=a.workers))
            print(f"round {k}: local {local[-1]['logs_per_min']:.1f} logs/min", file=sys.stderr)
            if use_ray:
                rays.append(bench_ray(paths, d / f"ray{k}", a.rate, a.workers))
                print(f"round {k}: ray {rays[-1]['logs_per_min']:.1f} logs/min", file=sys.stderr)
        res["local"] = _median_run(local, a.logs)
        res["resume"] = timed_batch(paths, d / "local0", a.rate, workers=a.workers)
        if use_ray:
            res["ray"] = _median_run(rays, a.logs)
            res["ray_overhead_s_per_log"] = (
                res["ray"]["median_wall_s"] - res["local"]["median_wall_s"]
            ) / a.logs
    per_core = 60.0 / task["median_s"]
    res["ideal_logs_per_min"] = per_core * a.workers
    res["sizing"] = (
        f"about {per_core:.1f} logs/min per core at {a.ticks} ticks and {a.rate:g} Hz sets "
        f"(one log = one single-threaded task): C cores ~ {per_core:.1f} * C logs/min, "
        "plus the Ray start-up once"
    )
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
