"""I/O benchmark of the ecmp_viz log format (the analysis half is added later).

Measures, on synthetic TORO-sized ticks (31 joints, 2 feet, controller channel):

* writer cost per tick: in process, and with the background writer (CPU of the
  calling process, and wall time per tick when ticks are paced at 1 kHz-like
  spacing), against the 100 µs budget (10 % of a 1 ms tick), and against a
  baseline of ``json.dumps`` of the same records measured in the same process;
* write and read throughput (messages/s, frames/s);
* time to open a 10-minute 1 kHz log and read its last frame;
* peak memory (max RSS of a fresh process) iterating a 1-hour log, written
  at a lower rate (``--hour-rate-hz``, default 100 Hz = 360 000 frames) because
  writing 3.6 M ticks takes too long on this machine.

Run: ``python benchmarks/io_analysis.py [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

from loaders._encode import jsonable
from loaders.reader import LogReader
from loaders.writer import LogWriter, open_log

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the synthetic-log fixture
from synthetic import synthetic_meta, synthetic_tick  # noqa: E402


def _ticks(n: int) -> list[dict]:
    return [synthetic_tick(i) for i in range(n)]


def bench_writer(tmp: Path, ticks: list[dict], n: int) -> dict[str, float]:
    meta = synthetic_meta()
    # baseline: plain json.dumps of the same records, no MCAP at all
    t0 = time.perf_counter()
    for i in range(n):
        rec = ticks[i % len(ticks)]
        for k in ("state", "centroidal", "controller"):
            json.dumps(jsonable(rec[k]))
        json.dumps(jsonable({"contacts": rec["contacts"]}))
    base = (time.perf_counter() - t0) / n * 1e6
    t0 = time.perf_counter()
    with LogWriter(tmp / "w.mcap", meta) as w:
        for i in range(n):
            w.write_tick(i * 1_000_000, **ticks[i % len(ticks)])
    inproc = (time.perf_counter() - t0) / n * 1e6
    msgs = n * 4 + sum(1 for i in range(n) if ticks[i % len(ticks)]["disturbance"])
    w = open_log(tmp / "bg.mcap", meta, background=True)
    c0 = time.process_time()
    for i in range(n):
        w.write_tick(i * 1_000_000, **ticks[i % len(ticks)])
    bg_cpu = (time.process_time() - c0) / n * 1e6
    w.finish()
    # paced: 400 µs of busy "simulation" per tick (the sim's measured median)
    m = min(n, 3000)
    w = open_log(tmp / "bg2.mcap", meta, background=True)
    spent = 0.0
    for i in range(m):
        end = time.perf_counter() + 400e-6
        while time.perf_counter() < end:
            pass
        a = time.perf_counter()
        w.write_tick(i * 1_000_000, **ticks[i % len(ticks)])
        spent += time.perf_counter() - a
    w.finish()
    return {
        "json_dumps_baseline_us_per_tick": base,
        "inprocess_us_per_tick": inproc,
        "inprocess_vs_baseline": inproc / base,
        "background_cpu_us_per_tick": bg_cpu,
        "background_paced_wall_us_per_tick": spent / m * 1e6,
        "write_messages_per_s": msgs / (inproc * 1e-6 * n),
        "file_bytes_per_tick": os.path.getsize(tmp / "w.mcap") / n,
    }


def bench_read(path: Path) -> dict[str, float]:
    with LogReader(path) as r:
        n = len(r)
        t0 = time.perf_counter()
        k = sum(1 for _ in r.iter_frames(0, min(n, 20000)))
        dt = time.perf_counter() - t0
    return {"read_frames_per_s": k / dt, "read_messages_per_s": 4 * k / dt}


def write_long(path: Path, n: int, rate_hz: float, ticks: list[dict]) -> float:
    t0 = time.perf_counter()
    step = int(round(1e9 / rate_hz))
    with LogWriter(path, synthetic_meta(rate_hz=rate_hz)) as w:
        for i in range(n):
            w.write_tick(i * step, **ticks[i % len(ticks)])
    return time.perf_counter() - t0


def bench_open_jump(path: Path) -> dict[str, float]:
    t0 = time.perf_counter()
    r = LogReader(path)
    t1 = time.perf_counter()
    f = r.frame(len(r) - 1)
    t2 = time.perf_counter()
    out = {
        "frames": len(r),
        "chunks": r.chunk_count,
        "open_s": t1 - t0,
        "jump_to_last_s": t2 - t1,
        "last_t_s": f.log_time_ns * 1e-9,
        "file_MB": os.path.getsize(path) / 1e6,
    }
    r.close()
    return out


_MEM_CHILD = """
import resource, sys, time
from loaders.reader import LogReader
r = LogReader(sys.argv[1])
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.perf_counter()
n = sum(1 for f in r if f.is_finite)
dt = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(n, dt, base / 1024, peak / 1024, r.times_ns.nbytes / 1e6)
"""


def bench_iter_memory(path: Path) -> dict[str, float]:
    """Iterate every frame in a fresh process; peak RSS before and after iterating."""
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-c", _MEM_CHILD, str(path)], capture_output=True, text=True, check=True
    ).stdout.split()
    n, dt, base, peak, idx = (float(x) for x in out)
    return {
        "frames": int(n),
        "iterate_s": dt,
        "frames_per_s": n / dt,
        "rss_after_open_MB": base,
        "rss_peak_MB": peak,
        "index_MB": idx,
    }


def bench_analysis(path: Path, tmp: Path) -> dict[str, float]:
    """Analysis frames/s (sets at every frame) on one and on two processes, same log."""
    import time

    from ecmp_viz.pipeline.analyze import analyze_log

    out = {}
    for workers in (1, 2):
        t0 = time.perf_counter()
        s = analyze_log(path, tmp / f"an{workers}", rate_hz=None, workers=workers)
        dt = time.perf_counter() - t0
        out[f"frames_per_s_{workers}_proc"] = s["analysed_frames"] / dt
    out["speedup_2_vs_1"] = out["frames_per_s_2_proc"] / out["frames_per_s_1_proc"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (smoke run)")
    ap.add_argument("--hour-rate-hz", type=float, default=100.0)
    ap.add_argument("--keep", type=Path, default=None, help="directory to keep the logs in")
    args = ap.parse_args()
    ticks = _ticks(2000)
    with tempfile.TemporaryDirectory() as d:
        tmp = args.keep or Path(d)
        tmp.mkdir(parents=True, exist_ok=True)
        n_w = 2000 if args.quick else 10000
        res = {"writer": bench_writer(tmp, ticks, n_w)}
        res["read"] = bench_read(tmp / "w.mcap")
        write_long(tmp / "an.mcap", 400 if args.quick else 2000, 1000.0, ticks)
        res["analysis"] = bench_analysis(tmp / "an.mcap", tmp)
        n10 = 20_000 if args.quick else 600_000
        res["ten_minute_write_s"] = write_long(tmp / "ten.mcap", n10, 1000.0, ticks)
        res["ten_minute_open_jump"] = bench_open_jump(tmp / "ten.mcap")
        n_h = 20_000 if args.quick else int(3600 * args.hour_rate_hz)
        write_long(tmp / "hour.mcap", n_h, args.hour_rate_hz, ticks)
        res["hour_iterate"] = {"rate_hz": args.hour_rate_hz, **bench_iter_memory(tmp / "hour.mcap")}
    print(json.dumps(res, indent=2, default=float))


if __name__ == "__main__":
    main()
