"""The report's autopsy section: verdict, cause, rescue, contact events, capture margin.

Every string that comes from the log (contact names) is HTML-escaped here.
"""

from __future__ import annotations

import html
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ecmp_viz.analysis.report_plots import line_plot

_EVENT_VERB = {
    "cop": "tilting (CoP at its limit)",
    "friction": "sliding (friction at its limit)",
    "torsion_upper": "twisting (upper torsion limit)",
    "torsion_lower": "twisting (lower torsion limit)",
    "unilateral": "unloading",
    "point_limits": "at its force limits",
}


def _f(v: object, unit: str = "", digits: int = 3) -> str:
    if v is None:
        return "—"
    if isinstance(v, (int, float)):
        return f"{float(v):.{digits}g}{(' ' + unit) if unit else ''}"
    return html.escape(str(v))


def _rescue_text(rescue: Mapping[str, Any]) -> str:
    parts = []
    if rescue.get("mu_required") is not None:
        parts.append(
            f"a friction coefficient μ ≥ {rescue['mu_required']:.3f} "
            f"(logged {_f(rescue.get('mu_logged'))})"
        )
    elif "mu_required" in rescue:
        parts.append("no friction coefficient up to 3 would have")
    if rescue.get("foot_length_required_m") is not None:
        parts.append(
            f"a foot {rescue['foot_length_required_m'] * 100:.1f} cm long "
            f"(logged {rescue['foot_length_logged_m'] * 100:.1f} cm)"
        )
    if rescue.get("foot_width_required_m") is not None:
        parts.append(
            f"a foot {rescue['foot_width_required_m'] * 100:.1f} cm wide "
            f"(logged {rescue['foot_width_logged_m'] * 100:.1f} cm)"
        )
    if rescue.get("step_distance_m"):
        parts.append(
            f"a step moving the support {rescue['step_distance_m'] * 100:.1f} cm towards ξ"
        )
    if not parts:
        return ""
    return (
        f"<p><b>What would have saved it</b> (state frozen at t = {_f(rescue.get('t_s'), 's')}): "
        + "; or ".join(parts)
        + ".</p>"
    )


def verdict_html(summary: Mapping[str, Any]) -> str:
    """One paragraph naming the fall, its cause (constraint, contact, time) and the rescue."""
    ap = summary.get("autopsy")
    if not isinstance(ap, Mapping):
        return "<p>No autopsy.</p>"
    if not ap.get("fell"):
        first = ap.get("first_saturation")
        sat = (
            f" First persistent saturation: {html.escape(str(first['constraint']))} of "
            f"<b>{html.escape(str(first['contact']))}</b> at {first['t_s']:.3f} s."
            if first
            else " No persistent contact saturation."
        )
        cm = _f(ap.get("capture_margin_min_m"), "m")
        return f"<p><b>No fall.</b>{sat} Minimum capture margin {cm}.</p>"
    cause = ap.get("cause") or {}
    con, contact = cause.get("constraint"), cause.get("contact")
    out = [
        f"<p><b>Fell at t = {_f(ap.get('fall_time_s'), 's', 4)}</b> "
        f"({html.escape(str(ap.get('fall_rule')))}).</p>"
    ]
    if con is not None:
        basis = ap.get("cause_basis")
        how = (
            "first persistent saturation never followed by a safe state"
            if basis == "saturation"
            else "limiting constraint at the capture loss"
        )
        out.append(
            f"<p><b>Cause: {html.escape(str(con))} of {html.escape(str(contact))}</b> — "
            f"{html.escape(_EVENT_VERB.get(str(con), str(con)))} from t = {cause['t_s']:.3f} s, "
            f"{_f(ap.get('cause_lead_s'), 's')} before the fall ({html.escape(how)}).</p>"
        )
    else:
        out.append("<p><b>Cause: not determined</b> (no saturation and no capture loss seen).</p>")
    out.append(
        f"<p>Capture lost (DCM outside the ankle set) at t = {_f(ap.get('capture_lost_s'), 's')}; "
        f"minimum capture margin {_f(ap.get('capture_margin_min_m'), 'm')}.</p>"
    )
    out.append(_rescue_text(ap.get("rescue") or {}))
    return "".join(out)


def events_table(events: Sequence[Mapping[str, Any]], limit: int = 40) -> str:
    """The contact events as a table (the first ``limit``)."""
    if not events:
        return "<p>No contact events.</p>"
    rows = "".join(
        f"<tr><td>{html.escape(str(e['contact']))}</td><td>{html.escape(str(e['event']))}</td>"
        f"<td>{e['t_start_s']:.3f}</td><td>{e['t_end_s']:.3f}</td>"
        f"<td>{html.escape(str(e.get('source', '')))}</td></tr>"
        for e in events[:limit]
    )
    more = f"<p>… {len(events) - limit} more in summary.json.</p>" if len(events) > limit else ""
    return (
        "<table><tr><th>contact</th><th>event</th><th>from [s]</th><th>to [s]</th>"
        f"<th>source</th></tr>{rows}</table>{more}"
    )


def autopsy_section(
    summary: Mapping[str, Any], capture: tuple[np.ndarray, np.ndarray, np.ndarray] | None
) -> str:
    """The whole section: verdict, capture-margin plot, events."""
    plot = ""
    if capture is not None:
        t, ankle, mod = capture
        plot = line_plot(
            "capture margin (positive: DCM inside)",
            t,
            {"ankle set": ankle, "modulated set": mod},
            "m",
        )
    return (
        "<h2>Fall autopsy</h2>"
        + verdict_html(summary)
        + plot
        + "<h3>Contact events</h3>"
        + events_table(summary.get("contact_events") or [])
    )
