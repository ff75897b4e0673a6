"""``index.html`` of ``ecmp-viz figures``: each figure beside the paper's caption.

Every string (our captions, the paper's, skip reasons, file names) is
HTML-escaped; the page loads only the PNG/SVG files next to it.
"""

from __future__ import annotations

import html
from collections.abc import Mapping, Sequence
from pathlib import Path

from ecmp_viz.figures.captions import PAPER_CAPTIONS
from ecmp_viz.figures.common import FigureResult, Skipped

_STYLE = (
    "body{font-family:sans-serif;margin:16px;max-width:1500px}"
    ".row{display:grid;grid-template-columns:minmax(0,3fr) minmax(0,2fr);gap:16px;"
    "border-top:1px solid #ccc;padding:10px 0}"
    ".row img{max-width:100%;height:auto}.paper{font-size:13px;color:#333}"
    ".ours{font-size:13px}"
)


def write_index(
    out: Path,
    results: Sequence[FigureResult],
    skipped: Sequence[Skipped],
    not_reproduced: Mapping[int, str],
    timings: Mapping[str, float],
    quick: bool,
) -> Path:
    """Write ``out/index.html``; returns its path."""
    e = html.escape
    rows = []
    for r in sorted(results, key=lambda r: r.number):
        png, svg = r.files
        rows.append(
            f"<div class='row' id='{e(r.key)}'><div><a href='{e(svg)}'>"
            f"<img src='{e(png)}' alt='{e(f'figure {r.number}')}'></a>"
            f"<p class='ours'><b>Ours.</b> {e(r.caption)} "
            f"<small>({r.seconds:.1f} s; <a href='{e(svg)}'>SVG</a>)</small></p></div>"
            f"<div class='paper'><b>Paper, figure {r.number}.</b> "
            f"{e(PAPER_CAPTIONS.get(r.number, '(no caption)'))}</div></div>"
        )
    skip = "".join(f"<li>Figure {s.number}: {e(s.reason)}</li>" for s in skipped)
    notr = "".join(f"<li>Figure {n}: {e(why)}</li>" for n, why in sorted(not_reproduced.items()))
    tim = ", ".join(f"{e(k)} {v:.1f} s" for k, v in timings.items())
    page = (
        "<!doctype html><html><head><meta charset='utf-8'><title>ecmp-viz figures</title>"
        f"<style>{_STYLE}</style></head><body><h1>The paper's figures, regenerated</h1>"
        "<p>Drawn with matplotlib by <code>ecmp-viz figures"
        f"{' --quick' if quick else ''}</code> from the bundled scenarios, demo logs, the "
        "Simulation #1 sweep and a new walking run, with the project's own geometry and "
        "control code (our TORO-like model, simulated in MuJoCo). Colours as in the paper: "
        "CoP blue, translational friction red, rotational friction orange (upper) / magenta "
        "(lower), feasible black, ankle set grey, recovering purple, V̇ = 0 green; CoM blue, "
        "DCM red, eCMP purple dots; desired values circled in black.</p>"
        f"<p>Data loading: {tim or 'none'}.</p>"
        + "".join(rows)
        + (f"<h2>Skipped in this run</h2><ul>{skip}</ul>" if skip else "")
        + f"<h2>Not reproduced</h2><ul>{notr}</ul></body></html>"
    )
    path = out / "index.html"
    path.write_text(page, encoding="utf-8")
    return path
