"""The fall autopsy's per-frame facts for the viewer (pure numpy, no viser).

Two sources, one shape (``PlaybackFrame.info``):

- raw-log playback calls the library (:mod:`ecmp_viz.analysis.contact_state`,
  :mod:`ecmp_viz.analysis.capture`) per played frame: :func:`frame_autopsy_info`;
- analysis playback reads the same fields from the analysis records
  (``contact_states``, ``capture_margin_ankle_m``, ...) and the summary's
  ``autopsy`` / ``contact_events`` (:func:`read_summary_autopsy`).

Keys of the info dict written here:

- ``capture_margin_ankle_m``: signed distance of ξ_xy to the ankle feasible set
  (e_z = 0, τ_c = 0), positive inside [m]; None without DCM or set;
- ``contact_states``: ``ContactState.to_json()`` per active contact (when the
  library is available);
- ``wrenches``: measured wrench per active contact name (world, about the
  contact origin), for drawing which sole edge the CoP is at.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ecmp_viz.geometry.frame import Frame
from ecmp_viz.scenario import Scenario

#: The per-contact events of the timeline, in drawing order (``ContactState`` flags).
EVENTS = ("tilting", "sliding", "twisting", "lifting")


@dataclass(frozen=True)
class ContactEvent:
    """One run of a contact event: ``contact`` was ``event`` from ``t_start_s`` to ``t_end_s``."""

    contact: str
    event: str
    t_start_s: float
    t_end_s: float


def capture_margin_ankle(scenario: Scenario) -> float | None:
    """Capture margin: signed distance of ξ_xy to the ankle feasible set, positive inside [m].

    The ankle set is the feasible set at e_z = 0, τ_c = 0 (the ankle strategy
    alone, sec. 5.1); inside, the DCM can be brought to rest without hip or
    height modulation. None without a DCM, without contacts or with an empty set.
    """
    fr = scenario.frame
    if fr.dcm is None or not fr.contacts:
        return None
    try:
        from ecmp_viz.analysis.capture import capture_margin
    except ImportError:  # the autopsy library is not merged: the same definition here
        return _capture_margin(fr, scenario.constraints)
    m = capture_margin(fr, fr.dcm[:2], e_z=0.0, tau_c=np.zeros(3))
    return None if m is None else float(m)


def _capture_margin(fr: Frame, constraints: tuple[str, ...]) -> float | None:
    if fr.dcm is None:
        return None
    from ecmp_viz.geometry import polygon as poly
    from ecmp_viz.geometry.sets import project_kinds

    v = project_kinds(fr.replace(e_z=0.0, tau_c=np.zeros(3)), constraints).vertices
    if v is None or len(v) < 3:
        return None
    return -float(poly.signed_distance(fr.dcm[:2], v))


def _contact_states(fr: Frame, wrenches: Sequence[np.ndarray | None]) -> list[dict] | None:
    try:
        from ecmp_viz.analysis.contact_state import contact_states
    except ImportError:
        return None
    return [s.to_json() for s in contact_states(fr, tuple(wrenches))]


def frame_autopsy_info(
    scenario: Scenario,
    wrenches: Sequence[np.ndarray | None],
    *,
    with_controller: bool,
    compute: bool = True,
) -> dict[str, Any]:
    """The autopsy facts of one raw-log frame (see the module docstring).

    Args:
        scenario: the frame (its contacts are the active ones, in log order).
        wrenches: measured wrench of each contact of ``scenario.frame.contacts``
            (None: not measured).
        with_controller: whether the log has a controller channel (kept for the
            status line: the limiting-constraint probe is e_nom then, else ξ).
        compute: False: only the wrenches (an analysis file brings the rest).
    """
    fr = scenario.frame
    info: dict[str, Any] = {
        "wrenches": {
            c.name: np.asarray(w, float) for c, w in zip(fr.contacts, wrenches) if w is not None
        },
        "has_controller": with_controller,
    }
    if not compute:
        return info
    info["capture_margin_ankle_m"] = capture_margin_ankle(scenario)
    states = _contact_states(fr, wrenches)
    if states is not None:
        info["contact_states"] = states
    return info


def flag(state: Mapping[str, Any], event: str) -> bool:
    """Whether a ``ContactState.to_json()`` dict shows ``event`` (twisting: either bound)."""
    if event == "twisting":
        return bool(state.get("twisting_upper") or state.get("twisting_lower"))
    return bool(state.get(event))


def contact_events(
    times_s: Sequence[float], states: Sequence[Sequence[dict[str, Any]] | None]
) -> list[ContactEvent]:
    """Runs of each contact's tilting / sliding / twisting / lifting over a sequence.

    Args:
        times_s: frame times [s].
        states: per frame, the ``ContactState.to_json()`` list (None: unknown).

    A run starts at the first frame with the flag and ends at the first frame
    without it (or at the last frame).
    """
    open_: dict[tuple[str, str], float] = {}
    out: list[ContactEvent] = []
    for t, frame_states in zip(times_s, states):
        on = set()
        for s in frame_states or ():
            for ev in EVENTS:
                if flag(s, ev):
                    on.add((str(s.get("contact", "")), ev))
        for key in list(open_):
            if key not in on:
                out.append(ContactEvent(key[0], key[1], open_.pop(key), float(t)))
        for key in on:
            open_.setdefault(key, float(t))
    t_end = float(times_s[-1]) if len(times_s) else 0.0
    out += [ContactEvent(c, e, t0, t_end) for (c, e), t0 in open_.items()]
    return sorted(out, key=lambda e: (e.contact, EVENTS.index(e.event), e.t_start_s))


def read_summary_autopsy(analysis: str | Path) -> tuple[dict | None, list[ContactEvent] | None]:
    """``autopsy`` and ``contact_events`` of the ``summary.json`` beside an analysis file.

    Returns (None, None) where the summary or the keys are missing or malformed
    (the viewer then falls back to the per-frame records).
    """
    p = Path(analysis).parent / "summary.json"
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None, None
    if not isinstance(d, dict):
        return None, None
    autopsy = d.get("autopsy") if isinstance(d.get("autopsy"), dict) else None
    events = None
    raw = d.get("contact_events")
    if isinstance(raw, list):
        events = []
        for e in raw:
            try:
                events.append(
                    ContactEvent(
                        str(e["contact"]),
                        str(e["event"]),
                        float(e["t_start_s"]),
                        float(e["t_end_s"]),
                    )
                )
            except (KeyError, TypeError, ValueError):
                continue
    return autopsy, events


def cause_of(autopsy: dict | None) -> tuple[str, str, float] | None:
    """(constraint, contact, t_s) of the autopsy's cause, or None (no fall / unknown)."""
    if not autopsy:
        return None
    c = autopsy.get("cause")
    if not isinstance(c, dict) or not c.get("constraint") or c.get("t_s") is None:
        return None
    try:
        return str(c["constraint"]), str(c.get("contact") or ""), float(c["t_s"])
    except (TypeError, ValueError):
        return None
