"""The fall autopsy's facts for the viewer (pure numpy, no viser): the library, never a copy.

Two sources, one shape (``PlaybackFrame.info`` and ``LoadedLog.autopsy`` /
``LoadedLog.events``):

- **raw-log playback** calls :mod:`ecmp_viz.analysis` on the played frames
  (default 50 Hz): the ankle capture margin per frame
  (:func:`~ecmp_viz.analysis.capture.capture_margin`), the contact states over
  the sequence (:func:`~ecmp_viz.analysis.contact_series.track_states`: from the
  measured wrench, else from the sole motion), their persistent events and the
  verdict (:func:`~ecmp_viz.analysis.autopsy.autopsy_from`). ``ecmp-viz analyze``
  runs the same functions on every tick, so its times can differ by a played
  frame period;
- **analysis playback** reads the per-frame fields of ``analysis.mcap``
  (``contact_states``, ``capture_margin_ankle_m``, ...) and the summary's
  ``autopsy`` / ``contact_events`` (:func:`read_summary_autopsy`).

Keys of the info dict: ``capture_margin_ankle_m`` (positive = ξ inside the
ankle set, [m]), ``contact_states`` (``ContactState.to_json()`` per contact of
the frame), ``wrenches`` (measured wrench per active contact: world, about the
contact origin; for drawing the sole edge the CoP is at).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ecmp_viz.analysis.autopsy import autopsy_from
from ecmp_viz.analysis.capture import ankle_height, capture_margin
from ecmp_viz.analysis.contact_series import ContactTrack, track_states
from ecmp_viz.analysis.events import EVENT_FLAGS, Event
from ecmp_viz.geometry.contacts import Contact
from ecmp_viz.scenario import Scenario

#: The per-contact events of the timeline, in drawing order.
EVENTS = tuple(EVENT_FLAGS)


def capture_margin_ankle(scenario: Scenario) -> float | None:
    """ξ's signed distance to the ankle feasible set, positive inside [m].

    The ankle set is the library's: e_z = 0 above the ground under the feet
    (:func:`~ecmp_viz.analysis.capture.ankle_height`), τ_c = 0 (sec. 5.1.1). None
    without a DCM, without contacts or with an empty set.
    """
    fr = scenario.frame
    if fr.dcm is None or not fr.contacts:
        return None
    m = capture_margin(
        fr, fr.dcm[:2], e_z=ankle_height(fr), tau_c=np.zeros(3), constraints=scenario.constraints
    )
    return None if m is None else float(m)


def frame_autopsy_info(
    scenario: Scenario, wrenches: Sequence[np.ndarray | None], *, compute: bool = True
) -> dict[str, Any]:
    """The per-frame facts of one raw-log frame (contact states come from :class:`Tracks`).

    Args:
        scenario: the frame (its contacts are the active ones, in log order).
        wrenches: measured wrench of each contact of ``scenario.frame.contacts`` (None:
            not measured).
        compute: False: only the wrenches (an analysis file brings the rest).
    """
    fr = scenario.frame
    info: dict[str, Any] = {
        "wrenches": {
            c.name: np.asarray(w, float) for c, w in zip(fr.contacts, wrenches) if w is not None
        }
    }
    if compute:
        info["capture_margin_ankle_m"] = capture_margin_ankle(scenario)
    return info


def flag(state: Mapping[str, Any], event: str) -> bool:
    """Whether a ``ContactState.to_json()`` dict shows ``event`` (twisting: either bound)."""
    return any(bool(state.get(f)) for f in EVENT_FLAGS.get(event, (event,)))


@dataclass
class _Rows:
    contact: Contact | None
    rows: dict[int, Any]


class Tracks:
    """Each contact's records over the played frames, for the library's contact states.

    :meth:`add` one played frame's log contacts (active or not) and its scenario
    (the active contacts' geometry); :meth:`states` gives contact → N states.
    """

    def __init__(self) -> None:
        self._by: dict[str, _Rows] = {}
        self.n = 0

    def add(self, log_contacts: Sequence[Any], scenario: Scenario) -> None:
        geo = {c.name: c for c in scenario.frame.contacts}
        for c in log_contacts:
            r = self._by.setdefault(c.name, _Rows(None, {}))
            r.rows[self.n] = c
            if r.contact is None and c.name in geo:
                r.contact = geo[c.name]
        self.n += 1

    def support_fz(self) -> np.ndarray:
        """Per played frame, Σ f_z of the log contacts' measured (world) wrenches [N],
        NaN where one lacks a wrench: the fall rule's support
        (:func:`~ecmp_viz.analysis.autopsy.fall_verdict`)."""
        fz = np.zeros(self.n)
        for r in self._by.values():
            for k, c in r.rows.items():
                w = c.wrench_N_Nm
                fz[k] += math.nan if w is None or len(w) < 3 else float(w[2])
        return fz

    def states(self, t_s: np.ndarray, mass_kg: float) -> dict[str, tuple[Any, ...]]:
        """contact → its states at ``t_s`` (contacts never active in the sequence: none)."""
        n = self.n
        out = {}
        for name, r in self._by.items():
            if r.contact is None:
                continue
            present, active = np.zeros(n, bool), np.zeros(n, bool)
            pos, R = np.full((n, 3), np.nan), np.tile(np.eye(3), (n, 1, 1))
            wr = np.full((n, 6), np.nan)
            for k, c in r.rows.items():
                present[k], active[k] = True, bool(c.active)
                pos[k], R[k] = c.position_m, c.R_world_contact
                if c.wrench_N_Nm is not None:
                    w = np.asarray(c.wrench_N_Nm, float)
                    wr[k] = np.concatenate([w, np.zeros(6 - len(w))]) if len(w) < 6 else w
            tr = ContactTrack(r.contact, present, active, pos, R, wr)
            out[name] = track_states(t_s, tr, mass_kg)
        return out


def playback_autopsy(
    frames: Sequence[Any], tracks: Tracks, mass_kg: float
) -> tuple[dict[str, Any], tuple[Event, ...]]:
    """The library's autopsy of a played sequence; also fills each frame's ``contact_states``.

    Args:
        frames: the :class:`~server.playback.PlaybackFrame` sequence (``info`` is updated).
        tracks: their log contacts (one :meth:`Tracks.add` per frame, same order).
        mass_kg: the robot's mass.

    Returns:
        (the summary-style ``autopsy`` dict, its contact events).
    """
    t = np.array([f.t_s for f in frames], float)
    states = tracks.states(t, mass_kg)
    for k, f in enumerate(frames):
        f.info["contact_states"] = [st[k].to_json() for st in states.values()]
    com_z = np.array([f.scenario.frame.com[2] for f in frames])
    quat = np.array([f.base_wxyz if f.base_wxyz is not None else (1.0, 0, 0, 0) for f in frames])
    cm = [f.info.get("capture_margin_ankle_m") for f in frames]

    def frame_at(t_s: float) -> tuple[Any, np.ndarray] | None:
        fr = frames[int(np.argmin(np.abs(t - t_s)))].scenario.frame
        return None if fr.dcm is None else (fr, fr.dcm[:2])

    ap = autopsy_from(
        t,
        com_z,
        quat,
        states,
        t,
        cm,
        frame_at=frame_at,
        support_fz_N=tracks.support_fz(),
        mass_kg=mass_kg,
    )
    return ap.to_json(), ap.events


def read_summary_autopsy(analysis: str | Path) -> tuple[dict | None, list[Event] | None]:
    """``autopsy`` and ``contact_events`` of the ``summary.json`` beside an analysis file.

    (None, None) where the summary or the keys are missing or malformed (the
    viewer then derives the events from the per-frame records).
    """
    p = Path(analysis).parent / "summary.json"
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None, None
    if not isinstance(d, dict):
        return None, None
    autopsy = d.get("autopsy") if isinstance(d.get("autopsy"), dict) else None
    raw = d.get("contact_events")
    if not isinstance(raw, list):
        return autopsy, None
    events = []
    for e in raw:
        try:
            events.append(
                Event(
                    str(e["contact"]),
                    str(e["event"]),
                    float(e["t_start_s"]),
                    float(e["t_end_s"]),
                    None if e.get("constraint") is None else str(e["constraint"]),
                    str(e.get("source", "")),
                )
            )
        except (KeyError, TypeError, ValueError, AttributeError):
            continue
    return autopsy, events


def cause_of(autopsy: Mapping[str, Any] | None) -> tuple[str, str, float] | None:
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
