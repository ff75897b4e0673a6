"""The limiting-constraint calls of ``analyze_frame`` on a log, recorded (tests and
benchmarks/limiting_warmstart.py share it)."""

from __future__ import annotations

import warnings
from pathlib import Path

import ecmp_viz.analysis.frame_analysis as FA
from ecmp_viz.geometry.coherent import CoherentProjector
from ecmp_viz.pipeline.analyze import frame_input
from loaders.reader import LogReader


def limiting_calls(
    path: str | Path, start: int = 0, step: int = 1, count: int | None = None
) -> list:
    """(frame, probe, kwargs without ``highs``) of every limiting call that
    ``analyze_frame`` makes on frames start, start + step, … (``count`` of them, None: to
    the end), the log analysed in order with one coherent projector as a worker does."""
    calls: list = []
    orig = FA.limiting_constraint

    def rec(fr, probe, **kw):  # noqa: ANN001, ANN202
        calls.append((fr, probe, {k: v for k, v in kw.items() if k != "highs"}))
        return orig(fr, probe, **kw)

    FA.limiting_constraint = rec  # type: ignore[assignment]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with LogReader(str(path)) as log:
                proj = CoherentProjector()
                stop = len(log) if count is None else min(len(log), start + count * step)
                for i in range(start, stop, step):
                    inp = frame_input(log.frame(i), log.meta, str(path), None)
                    FA.analyze_frame(inp, projector=proj, per_kind=False)
    finally:
        FA.limiting_constraint = orig  # type: ignore[assignment]
    return calls
