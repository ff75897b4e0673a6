"""Persistent intervals of per-frame flags: contact events (tilt, slide, twist, lift).

A flag series becomes events by two stated rules: runs separated by a gap of
at most ``gap_s`` are merged (a one-sample drop-out does not end a slide), and
a run counts only when it lasts at least ``min_s`` (its last sample time minus
its first, plus one sample period). Times in seconds from the log start.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ecmp_viz.analysis.contact_state import KIND_OF, ContactState

#: A saturation counts when it persists at least this long [s] (DESIGN.md contract 3).
PERSIST_S = 0.03
#: Runs of a flag separated by at most this are one event [s].
GAP_S = 0.02
#: Event names of summary.json "contact_events" and the flags they read.
EVENT_FLAGS = {
    "tilting": ("tilting",),
    "sliding": ("sliding",),
    "twisting": ("twisting_upper", "twisting_lower"),
    "lifting": ("lifting",),
}


@dataclass(frozen=True)
class Event:
    """One persistent interval of one flag of one contact.

    Attributes:
        contact: contact name; event: "tilting" | "sliding" | "twisting" | "lifting".
        t_start_s, t_end_s: first and last sample time of the run [s].
        constraint: the constraint kind saturated (cop, friction, torsion_upper,
            torsion_lower; the one of the run's first sample for twisting), None for lifting.
        source: where the flags came from ("wrench" | "kinematics").
    """

    contact: str
    event: str
    t_start_s: float
    t_end_s: float
    constraint: str | None
    source: str

    def to_json(self) -> dict[str, object]:
        return {
            "contact": self.contact,
            "event": self.event,
            "t_start_s": self.t_start_s,
            "t_end_s": self.t_end_s,
            "constraint": self.constraint,
            "source": self.source,
        }


def runs(
    t_s: np.ndarray, mask: np.ndarray, *, min_s: float = PERSIST_S, gap_s: float = GAP_S
) -> list[tuple[int, int]]:
    """Index runs [i0, i1] (inclusive) of ``mask`` after gap merging and the duration rule."""
    t = np.asarray(t_s, float)
    m = np.asarray(mask, bool)
    if not len(m) or not m.any():
        return []
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    pad = np.concatenate([[False], m, [False]]).astype(np.int8)
    d = np.diff(pad)
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    merged: list[list[int]] = []
    for a, b in zip(starts, ends):
        if merged and t[a] - t[merged[-1][1]] <= gap_s + 1e-9 + dt:
            merged[-1][1] = int(b)
        else:
            merged.append([int(a), int(b)])
    return [(a, b) for a, b in merged if t[b] - t[a] + dt >= min_s - 1e-9]


def contact_events(
    t_s: np.ndarray,
    states: Mapping[str, Sequence[ContactState]],
    *,
    min_s: float = PERSIST_S,
    gap_s: float = GAP_S,
) -> list[Event]:
    """Persistent tilt/slide/twist/lift events of every contact, sorted by start time.

    Args:
        t_s: (N,) sample times [s]; states: contact -> its N states at those times.
    """
    out: list[Event] = []
    for name, st in states.items():
        if not st:
            continue
        for ev, flags in EVENT_FLAGS.items():
            mask = np.array([any(getattr(s, f) for f in flags) for s in st])
            for a, b in runs(t_s, mask, min_s=min_s, gap_s=gap_s):
                kind = None
                if ev != "lifting":
                    first = st[a]
                    flag = next((f for f in flags if getattr(first, f)), flags[0])
                    kind = KIND_OF[flag]
                out.append(Event(name, ev, float(t_s[a]), float(t_s[b]), kind, st[a].source))
    out.sort(key=lambda e: (e.t_start_s, e.contact, e.event))
    return out
