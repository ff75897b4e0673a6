"""Cost of the fall autopsy in ``analyze``: the same logs with and without it, one process.

For each log, ``ecmp_viz.pipeline.analyze.analyze_log`` runs alternately with
``autopsy=False`` (the baseline: sets, realised eCMP, phases, summary, report;
no contact states, capture margins, limiting-constraint LP or autopsy) and
``autopsy=True``, ``--rounds`` times each, in this process (``workers=1``, so
the machine's other load affects both alike); medians of the process CPU time
and the ratio are printed.

Logs: the bundled demo logs (100 Hz, every frame analysed: ``rate=None``) and a
synthetic 1 kHz log (``tests/synthetic.py``, 5 s; sets at 100 Hz, contact states
at every tick). Goal (issue 11): at most +30 %.

Run: ``python benchmarks/autopsy.py [--rounds 3] [--quick]``.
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

from ecmp_viz.pipeline.analyze import analyze_log
from loaders.writer import LogWriter

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the synthetic-log fixture
from synthetic import synthetic_meta, synthetic_tick  # noqa: E402

DEMO = Path(__file__).resolve().parents[1] / "assets" / "demo"


def _synthetic(path: Path, ticks: int) -> Path:
    with LogWriter(path, synthetic_meta()) as w:
        for i in range(ticks):
            w.write_tick(i * 1_000_000, **synthetic_tick(i))
    return path


def _time(log: Path, out: Path, rate: float | None, autopsy: bool) -> float:
    """CPU seconds of this process (workers=1): less sensitive to other jobs than wall time."""
    t0 = time.process_time()
    analyze_log(log, out, rate_hz=rate, workers=1, autopsy=autopsy)
    return time.process_time() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="one demo log, 1 s synthetic, 1 round")
    args = ap.parse_args()
    rounds = 1 if args.quick else args.rounds
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        logs: list[tuple[str, Path, float | None]] = [
            (n, DEMO / f"{n}.mcap", None)
            for n in (
                ("balance-push-ankle",)
                if args.quick
                else ("balance-push", "balance-push-ankle", "multi-contact-ankle")
            )
        ]
        logs.append(
            ("synthetic-1kHz", _synthetic(d / "syn.mcap", 1000 if args.quick else 5000), 100.0)
        )
        rows = []
        for name, log, rate in logs:
            _time(log, d / "warm", rate, True)  # imports, HiGHS, caches
            base, full = [], []
            for _ in range(rounds):
                base.append(_time(log, d / "b", rate, False))
                full.append(_time(log, d / "f", rate, True))
            b, f = statistics.median(base), statistics.median(full)
            rows.append(
                {
                    "log": name,
                    "baseline_s": round(b, 3),
                    "autopsy_s": round(f, 3),
                    "added_pct": round(100.0 * (f / b - 1.0), 1),
                }
            )
            print(json.dumps(rows[-1]), flush=True)
        tb = sum(r["baseline_s"] for r in rows)
        tf = sum(r["autopsy_s"] for r in rows)
        print(
            json.dumps(
                {
                    "total_baseline_s": round(tb, 3),
                    "total_autopsy_s": round(tf, 3),
                    "added_pct": round(100.0 * (tf / tb - 1.0), 1),
                    "rounds": rounds,
                    "load_avg_1min": os.getloadavg()[0],
                }
            )
        )


if __name__ == "__main__":
    main()
