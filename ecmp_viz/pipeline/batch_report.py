"""The dataset level of a batch: the table (CSV, Parquet) and index.html (inline SVG).

Rows are the per-log dicts of :mod:`ecmp_viz.pipeline.batch` (plain str/number/bool/None).
Every string that came from a log (names, tags, errors) is HTML-escaped; the
page has no script and loads nothing.
"""

from __future__ import annotations

import csv
import html
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any
from urllib.parse import quote

import numpy as np

from ecmp_viz.geometry.constraints import KINDS

#: Columns copied from a log's summary.json (``ecmp_viz.pipeline.batch`` fills them).
SUMMARY_COLUMNS = (
    "fell",
    "recovery_time_s",
    "max_dcm_error_m",
    "final_dcm_error_m",
    "time_outside_feasible_s",
    "duration_s",
    "frames",
    "analysed_frames",
)
#: Columns every row has, in table order (tag_* after "seed"; then limiting_*_s, phase_*_s).
BASE_COLUMNS = (
    "log",
    "status",
    "error",
    "robot",
    "policy",
    "seed",
    *SUMMARY_COLUMNS,
    "pushes",
    "warnings",
    "result_dir",
    "path",
    "elapsed_s",
)


def table_columns(rows: Sequence[dict[str, Any]]) -> list[str]:
    """BASE_COLUMNS, then the union of tag_*, limiting_*_s and phase_*_s columns (sorted)."""
    keys = {k for r in rows for k in r}
    lim = [f"limiting_{k}_s" for k in KINDS]
    lim += sorted(k for k in keys if k.startswith("limiting_") and k not in lim)
    tags = sorted(k for k in keys if k.startswith("tag_"))
    phases = sorted(k for k in keys if k.startswith("phase_"))
    cols = list(BASE_COLUMNS[:6]) + tags + list(BASE_COLUMNS[6:]) + lim + phases
    return cols + sorted(keys - set(cols))


def write_csv(path: Path, rows: Sequence[dict[str, Any]], columns: Sequence[str]) -> None:
    """The table as CSV (empty cell for a missing value)."""
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(columns)
        for r in rows:
            w.writerow(["" if r.get(c) is None else r[c] for c in columns])
    os.replace(tmp, path)


def _arrow_type(pa: Any, values: list[Any]) -> Any:
    vals = [v for v in values if v is not None]
    if vals and all(isinstance(v, bool) for v in vals):
        return pa.bool_()
    if vals and all(isinstance(v, int) and not isinstance(v, bool) for v in vals):
        return pa.int64()
    if vals and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
        return pa.float64()
    return pa.string()


def write_parquet(path: Path, rows: Sequence[dict[str, Any]], columns: Sequence[str]) -> bool:
    """The table as Parquet if pyarrow is importable (False when it is not).

    A column of mixed types (e.g. a tag that is a number in one log, a string in
    another) is written as strings.
    """
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return False
    arrays, fields = [], []
    for c in columns:
        vals = [r.get(c) for r in rows]
        t = _arrow_type(pa, vals)
        if t == pa.string():
            vals = [None if v is None else str(v) for v in vals]
        elif t == pa.float64():
            vals = [None if v is None else float(v) for v in vals]
        arrays.append(pa.array(vals, type=t))
        fields.append(pa.field(c, t))
    tmp = path.with_name(f".{path.name}.tmp")
    pq.write_table(pa.Table.from_arrays(arrays, schema=pa.schema(fields)), tmp)
    os.replace(tmp, path)
    return True


# ---------------------------------------------------------------- index.html

_CSS = """
body{font-family:system-ui,sans-serif;margin:1.5em;color:#222}
h1{font-size:1.4em} h2{font-size:1.1em;margin-top:1.6em}
table{border-collapse:collapse;font-size:.85em} td,th{border:1px solid #ccc;padding:2px 6px}
th{background:#f2f2f2} td.num{text-align:right} tr.err td{background:#fde8e8}
.grid{display:flex;flex-wrap:wrap;gap:1em} figure{margin:0}
figcaption{font-size:.85em;text-align:center}
"""
#: (column, title, unit) of the histograms.
HISTOGRAMS = (
    ("recovery_time_s", "recovery time", "s"),
    ("max_dcm_error_m", "peak DCM error", "m"),
    ("time_outside_feasible_s", "time outside the feasible set", "s"),
    ("final_dcm_error_m", "final DCM error", "m"),
)
_W, _H, _PAD = 320, 170, 28


def _e(v: Any) -> str:
    return html.escape("" if v is None else str(v), quote=True)


def _fmt(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.4g}"
    return str(v)


def _numbers(rows: Sequence[dict[str, Any]], col: str) -> np.ndarray:
    vals = [r.get(col) for r in rows]
    xs = [
        float(v)
        for v in vals
        if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    ]
    return np.array(xs, float)


def histogram_svg(values: np.ndarray, title: str, unit: str, bins: int = 20) -> str:
    """An inline SVG histogram (counts per bin; "no data" when values is empty)."""
    head = f'<svg xmlns="http://www.w3.org/2000/svg" width="{_W}" height="{_H}" role="img">'
    parts = [head, f"<title>{_e(title)}</title>"]
    base, top, left, right = _H - _PAD, 10, _PAD + 6, _W - 8
    parts.append(f'<line x1="{left}" y1="{base}" x2="{right}" y2="{base}" stroke="#444"/>')
    if not len(values):
        parts.append(f'<text x="{_W / 2}" y="{_H / 2}" text-anchor="middle">no data</text></svg>')
        return "".join(parts)
    lo, hi = float(values.min()), float(values.max())
    if hi - lo < 1e-12 * max(1.0, abs(lo)):
        lo, hi = lo - 0.5 * max(abs(lo), 1e-3), hi + 0.5 * max(abs(hi), 1e-3)
    counts, edges = np.histogram(values, bins=bins, range=(lo, hi))
    cmax = max(1, int(counts.max()))
    bw = (right - left) / len(counts)
    for i, c in enumerate(counts):
        h = (base - top) * c / cmax
        x = left + i * bw
        parts.append(
            f'<rect x="{x:.1f}" y="{base - h:.1f}" width="{max(bw - 1, 0.5):.1f}" '
            f'height="{h:.1f}" fill="#3b6ea5"><title>{edges[i]:.4g} to {edges[i + 1]:.4g} '
            f"{_e(unit)}: {c}</title></rect>"
        )
    ty = base + 14
    parts.append(f'<text x="{left}" y="{ty}" font-size="10">{lo:.3g}</text>')
    parts.append(f'<text x="{right}" y="{ty}" font-size="10" text-anchor="end">{hi:.3g}</text>')
    parts.append(
        f'<text x="{(left + right) / 2}" y="{ty + 12}" font-size="10" '
        f'text-anchor="middle">{_e(unit)} (n={len(values)})</text>'
    )
    parts.append(f'<text x="2" y="{top + 8}" font-size="10">{cmax}</text></svg>')
    return "".join(parts)


def bars_svg(items: Sequence[tuple[str, float]], unit: str) -> str:
    """Horizontal bars (label, value) as inline SVG."""
    h = 18 * max(1, len(items)) + 20
    vmax = max([v for _, v in items] + [1e-12])
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{_W + 120}" height="{h}" role="img">']
    for i, (label, v) in enumerate(items):
        y = 10 + 18 * i
        w = (_W - 60) * v / vmax
        parts.append(
            f'<text x="0" y="{y + 12}" font-size="11">{_e(label)}</text>'
            f'<rect x="120" y="{y}" width="{w:.1f}" height="14" fill="#c0504d"/>'
            f'<text x="{124 + w:.1f}" y="{y + 12}" font-size="11">{v:.4g} {_e(unit)}</text>'
        )
    parts.append("</svg>")
    return "".join(parts)


def _by_policy(ok: Sequence[dict[str, Any]]) -> str:
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in ok:
        groups.setdefault(_fmt(r.get("policy")) or "(none)", []).append(r)
    out = [
        "<table><tr><th>policy</th><th>logs</th><th>fell</th><th>median recovery [s]</th>"
        "<th>median peak DCM error [m]</th><th>mean time outside [s]</th></tr>"
    ]
    for name in sorted(groups):
        g = groups[name]
        fell = sum(1 for r in g if r.get("fell") is True)
        rec = _numbers(g, "recovery_time_s")
        err = _numbers(g, "max_dcm_error_m")
        outs = _numbers(g, "time_outside_feasible_s")
        med = lambda a: _fmt(float(np.median(a))) if len(a) else ""  # noqa: E731
        out.append(
            f"<tr><td>{_e(name)}</td><td class=num>{len(g)}</td>"
            f"<td class=num>{fell} ({100 * fell / len(g):.0f} %)</td>"
            f"<td class=num>{med(rec)}</td><td class=num>{med(err)}</td>"
            f"<td class=num>{_fmt(float(outs.mean())) if len(outs) else ''}</td></tr>"
        )
    return "".join(out) + "</table>"


_LOG_COLS = (
    ("robot", "robot"),
    ("policy", "policy"),
    ("seed", "seed"),
    ("fell", "fell"),
    ("recovery_time_s", "recovery [s]"),
    ("max_dcm_error_m", "peak DCM err [m]"),
    ("time_outside_feasible_s", "outside [s]"),
    ("duration_s", "duration [s]"),
    ("error", "error"),
)


def _log_table(rows: Sequence[dict[str, Any]]) -> str:
    out = ["<table><tr><th>log</th><th>status</th>"]
    out += [f"<th>{_e(t)}</th>" for _, t in _LOG_COLS]
    out.append("</tr>")
    for r in rows:
        ok = r.get("status") == "ok"
        name = _e(r.get("log"))
        link = f'<a href="{_e(quote(str(r.get("result_dir"))))}/report.html">{name}</a>'
        out.append(f'<tr class="{"ok" if ok else "err"}"><td>{link if ok else name}</td>')
        out.append(f"<td>{_e(r.get('status'))}</td>")
        for c, _ in _LOG_COLS:
            v = r.get(c)
            num = isinstance(v, (int, float)) and not isinstance(v, bool)
            out.append(f"<td{' class=num' if num else ''}>{_e(_fmt(v))}</td>")
        out.append("</tr>")
    return "".join(out) + "</table>"


def render_index(rows: Sequence[dict[str, Any]], info: dict[str, Any]) -> str:
    """index.html: counts, histograms, seconds per limiting constraint and phase, tables."""
    ok = [r for r in rows if r.get("status") == "ok"]
    fell = sum(1 for r in ok if r.get("fell") is True)
    norec = sum(1 for r in ok if r.get("pushes") and r.get("recovery_time_s") is None)
    notes = {"recovery_time_s": f" ({norec} pushed logs did not recover)" if norec else ""}
    figs = "".join(
        f"<figure>{histogram_svg(_numbers(ok, c), t, u)}"
        f"<figcaption>{_e(t)}{notes.get(c, '')}</figcaption></figure>"
        for c, t, u in HISTOGRAMS
    )
    cols = sorted({k for r in ok for k in r})
    lim = [(k, float(sum(_numbers(ok, f"limiting_{k}_s")))) for k in KINDS]
    lim += [
        (c[9:-2], float(sum(_numbers(ok, c))))
        for c in cols
        if c.startswith("limiting_") and c[9:-2] not in KINDS
    ]
    ph = [(c[6:-2], float(sum(_numbers(ok, c)))) for c in cols if c.startswith("phase_")]
    return (
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>ecmp-viz batch</title>"
        f"<style>{_CSS}</style></head><body><h1>ecmp-viz batch: {len(rows)} logs</h1>"
        f"<p>{len(ok)} analysed, {len(rows) - len(ok)} failed, {fell} fell "
        f"({_e(info.get('computed'))} computed now, {_e(info.get('skipped'))} reused; "
        f"executor {_e(info.get('executor'))}). Table: <a href='summary.csv'>summary.csv</a>"
        + (" and <a href='summary.parquet'>summary.parquet</a>" if info.get("parquet") else "")
        + f".</p><h2>Distributions</h2><div class=grid>{figs}</div>"
        "<h2>Seconds per limiting constraint (all logs)</h2>"
        + bars_svg(lim, "s")
        + "<h2>Seconds per phase (all logs)</h2>"
        + bars_svg(ph, "s")
        + "<h2>By policy</h2>"
        + _by_policy(ok)
        + "<h2>Logs</h2>"
        + _log_table(rows)
        + "</body></html>\n"
    )
