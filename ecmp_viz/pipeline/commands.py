"""``ecmp-viz analyze`` glue.

One log → :mod:`ecmp_viz.pipeline.analyze`, many → :mod:`ecmp_viz.pipeline.batch`;
apart from both so that neither imports the other.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from ecmp_viz.pipeline.analyze import DEFAULT_RATE_HZ, AnalysisError, analyze_log
from ecmp_viz.pipeline.batch import batch_command


def analyze_command(args: Any) -> int:
    """CLI glue (``ecmp-viz analyze LOG... --out DIR``)."""
    logs: Iterable[str] = args.log
    rate = getattr(args, "rate", DEFAULT_RATE_HZ)
    logs = list(logs)
    if len(logs) > 1 or Path(logs[0]).is_dir() or getattr(args, "executor", "local") == "ray":
        return batch_command(args)
    p = Path(logs[0])
    if not p.exists():
        raise AnalysisError(p, "no such file")
    summary = analyze_log(p, args.out, rate_hz=None if rate == 0 else rate)
    for w in summary["warnings"]:
        print(f"ecmp-viz: warning: {w}", file=sys.stderr)
    print(
        json.dumps(
            {
                k: summary[k]
                for k in (
                    "frames",
                    "duration_s",
                    "fell",
                    "max_dcm_error_m",
                    "time_outside_feasible_s",
                )
            }
        )
    )
    return 0
