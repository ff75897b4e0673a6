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

The machine's 1-minute load average is recorded around each batch: on a
shared machine other processes' load changes the figures (a load above the
core count slows every executor alike, but not equally over time).

Sizing: a cluster of C cores analyses about ``60 * C / per_task_s`` logs per
minute at these log sizes (the task is one log, single-threaded); the
benchmark prints that line for this machine's per-task cost.

Run: ``python benchmarks/batch.py [--logs 100] [--ticks 1000] [--rate 50] [--quick] [--no-ray]``.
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

from loaders.batch import LogJob, analyze_many, run_job
from loaders.synthetic import synthetic_meta, synthetic_tick
from loaders.writer import LogWriter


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


def timed_batch(paths: list[Path], out: Path, rate: float, **kw) -> dict[str, float]:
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


def bench_ray(paths: list[Path], out: Path, rate: float, cpus: int) -> dict[str, object]:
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
    return {
        "startup_s": startup,
        "empty_task_ms": per_empty * 1e3,
        "empty_tasks_per_s_on_cpus": 1.0 / per_empty,
        **batch,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", type=int, default=100)
    ap.add_argument("--ticks", type=int, default=1000, help="ticks per log (1 kHz)")
    ap.add_argument("--rate", type=float, default=50.0, help="set computations [Hz]")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--quick", action="store_true", help="12 logs of 300 ticks (smoke run)")
    ap.add_argument("--no-ray", action="store_true")
    a = ap.parse_args()
    if a.quick:
        a.logs, a.ticks = 12, 300
    res: dict[str, object] = {
        "logs": a.logs,
        "ticks_per_log": a.ticks,
        "set_rate_hz": a.rate,
        "cores": os.cpu_count(),
        "workers": a.workers,
    }
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        (d / "logs").mkdir()
        t0 = time.perf_counter()
        paths = write_logs(d / "logs", a.logs, a.ticks)
        res["write_logs_s"] = time.perf_counter() - t0
        task = per_task_cost(paths, d / "serial", a.rate, min(5, a.logs - 1))
        res["per_task"] = task
        print(f"per-task cost (1 core, in process): {task['median_s']:.3f} s/log", file=sys.stderr)
        res["local"] = timed_batch(paths, d / "local", a.rate, workers=a.workers)
        print(f"local: {res['local']['logs_per_min']:.1f} logs/min", file=sys.stderr)
        res["resume"] = timed_batch(paths, d / "local", a.rate, workers=a.workers)
        if not a.no_ray:
            try:
                import ray  # noqa: F401
            except ImportError:
                res["ray"] = "ray not installed"
            else:
                res["ray"] = bench_ray(paths, d / "ray", a.rate, a.workers)
                r = res["ray"]
                res["ray_overhead_s_per_log"] = (r["wall_s"] - res["local"]["wall_s"]) / a.logs
    ideal = 60.0 * a.workers / task["median_s"]
    res["ideal_logs_per_min"] = ideal
    res["sizing"] = (
        f"about {60.0 / task['median_s']:.1f} logs/min per core at {a.ticks} ticks and "
        f"{a.rate:g} Hz sets; C cores: ~{60.0 / task['median_s']:.1f} * C logs/min"
    )
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
