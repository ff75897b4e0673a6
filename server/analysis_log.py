"""Where the log of an analysis file is: the path ``ecmp-viz analyze`` recorded in it.

``analysis.mcap`` carries the analysed log's path in its ``ecmp_viz_analysis``
metadata record (``source``, as it was given to ``analyze``).
:func:`recorded_log_candidates` turns it into the places to look, in order:
relative to the analysis file's folder first (a moved pair of folders still
works), then as recorded (relative to the current directory, or absolute).
"""

from __future__ import annotations

from pathlib import Path

from ecmp_viz.pipeline.analyze import recorded_log_source

#: Name of the analysis metadata record (``ecmp_viz.pipeline.analyze.write_analysis_mcap``).
METADATA_NAME = "ecmp_viz_analysis"


def recorded_source(analysis: str | Path) -> str | None:
    """The log path recorded in an analysis file (None: none, or the file is unreadable)."""
    return recorded_log_source(analysis)


def recorded_log_candidates(analysis: str | Path) -> list[Path]:
    """The recorded log path: relative to the analysis's folder first, then as recorded."""
    src = recorded_source(analysis)
    if src is None:
        return []
    rec = Path(src)
    here = Path(analysis).resolve().parent
    out = []
    if not rec.is_absolute():
        out.append(here / rec)
    out.append(here / rec.name)
    out.append(rec)
    seen: list[Path] = []
    for p in out:
        if p not in seen:
            seen.append(p)
    return seen


def missing_log_message(analysis: str | Path, searched: str) -> str:
    """The error of an analysis whose log is in none of the places looked at."""
    src = recorded_source(analysis)
    if src is None:
        return f"analysis without its log (it records no log path): {searched}"
    tried = ", ".join(str(p) for p in recorded_log_candidates(analysis))
    return (
        f"analysis without its log: it records {src!r}, which is not at {tried} "
        f"(relative to the analysis, then as recorded); also {searched}"
    )
