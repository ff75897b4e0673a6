"""The fall autopsy in the viewer: contact-event timeline, unusable-frame list, cause in 3D.

- :func:`events_html`: one row per contact under the phase timeline, a bar for
  each run of tilting (CoP limit, blue), sliding (friction, red), twisting
  (torsion, orange) and lifting (grey), and the autopsy's cause as a mark;
- :func:`unusable_markdown`: how many played frames could not be used, which and why;
- :class:`CauseView`: in 3D, at the current frame, the saturated contacts'
  limit: the sole edge the CoP is at (tilting), the friction cone (sliding),
  a ring about the normal (twisting); the autopsy's cause drawn thicker and
  labelled from its instant on.

Every string from a file (contact names, reasons) goes through
:mod:`server.html`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import viser

from ecmp_viz.analysis.events import Event
from ecmp_viz.geometry.contacts import Contact, SurfaceContact
from ecmp_viz.geometry.frame import Frame
from server import colors, shapes
from server.autopsy_data import EVENTS, flag
from server.html import esc
from server.md import md_text

#: Colour of each contact event (the family colours of the sets).
EVENT_COLORS: dict[str, colors.RGB] = {
    "tilting": colors.SET_COLORS["cop"],
    "sliding": colors.SET_COLORS["friction"],
    "twisting": colors.SET_COLORS["torsion_upper"],
    "lifting": colors.GREY,
}
#: Constraint family of the autopsy → the event that shows it.
FAMILY_EVENT = {
    "cop": "tilting",
    "friction": "sliding",
    "torsion_upper": "twisting",
    "torsion_lower": "twisting",
}
CAUSE_RGB: colors.RGB = (235, 0, 80)
#: How many unusable frames the list shows.
_LIST = 40
_CONE_H = 0.12
_LIFT = 0.006


def events_html(
    events: Sequence[Event],
    t0: float,
    t1: float,
    t: float,
    cause: tuple[str, str, float] | None = None,
) -> str:
    """Rows of contact events over [t0, t1] [s] with a cursor at ``t`` (HTML, escaped).

    Seek targets in the page (server/client_js/client.js): a click on an event's
    bar (``data-ecmp-seek-t``: its start [s]) goes to the event's first frame; a
    click or drag elsewhere on a row (``data-ecmp-bar``, the same time window as
    the phase bar) to the time under the pointer.
    """
    span = max(t1 - t0, 1e-9)
    contacts = sorted({e.contact for e in events} | ({cause[1]} if cause and cause[1] else set()))
    x = 100.0 * (t - t0) / span
    rows = []
    for c in contacts:
        bars = []
        for e in events:
            if e.contact != c:
                continue
            k = EVENTS.index(e.event) if e.event in EVENTS else 0
            left = 100.0 * (e.t_start_s - t0) / span
            right = left + 100.0 * max(e.t_end_s - e.t_start_s, 0.0) / span
            if right < 0.0 or left > 100.0:  # outside the (zoomed) window
                continue
            left, w = max(left, 0.0), min(right, 100.0) - max(left, 0.0)
            col = colors.hex_color(EVENT_COLORS.get(e.event, colors.GREY))
            bars.append(
                f'<div data-ecmp-seek-t="{e.t_start_s:.6f}" '
                f'title="{esc(c)} {esc(e.event)} {e.t_start_s:.3f}-{e.t_end_s:.3f} s '
                '(click: go to its start)" '
                f'style="position:absolute;left:{left:.3f}%;width:{w:.3f}%;min-width:3px;'
                f'top:{1 + 2 * k}px;height:2px;background:{col};cursor:pointer"></div>'
            )
        if cause and cause[1] == c:
            cx = 100.0 * (cause[2] - t0) / span
            bars.append(
                f'<div data-ecmp-seek-t="{cause[2]:.6f}" '
                f'title="cause: {esc(cause[0])} of {esc(c)} at {cause[2]:.3f} s (click: go there)" '
                f'style="position:absolute;left:{cx:.3f}%;top:-2px;bottom:-2px;width:3px;cursor:pointer;'
                f'background:{colors.hex_color(CAUSE_RGB)}"></div>'
            )
        bars.append(
            f'<div style="position:absolute;left:{x:.3f}%;top:-2px;bottom:-2px;width:1px;'
            'background:#000;pointer-events:none"></div>'
        )
        rows.append(
            '<div style="display:flex;align-items:center;font-size:10px;margin:1px 0">'
            f'<span style="width:72px;overflow:hidden;white-space:nowrap">{esc(c)}</span>'
            '<div data-ecmp-bar="events" title="click: seek" '
            'style="position:relative;flex:1;height:10px;background:#f2f2f2;cursor:pointer">'
            + "".join(bars)
            + "</div></div>"
        )
    if not rows:
        rows.append('<div style="font-size:10px;color:#666">no contact events</div>')
    legend = " ".join(
        f'<span style="color:{colors.hex_color(EVENT_COLORS[e])}">■</span>{e}' for e in EVENTS
    )
    if cause:
        legend += (
            f' <span style="color:{colors.hex_color(CAUSE_RGB)}">▍</span>'
            f"cause: {esc(cause[0])} of {esc(cause[1] or '?')} at {cause[2]:.2f} s"
        )
    return "".join(rows) + f'<div style="font-size:10px">{legend}</div>'


def verdict_markdown(autopsy: Mapping[str, Any] | None) -> str:
    """One Markdown line of the autopsy: fall, cause, capture loss, rescue (escaped)."""
    if not autopsy:
        return ""

    def num(v: object, fmt: str) -> str | None:
        return format(v, fmt) if isinstance(v, (int, float)) and not isinstance(v, bool) else None

    parts = []
    if autopsy.get("fell"):
        t = num(autopsy.get("fall_time_s"), ".2f")
        rule = autopsy.get("fall_rule")
        parts.append(f"**fell** at {t} s" + (f" ({md_text(rule)})" if rule else ""))
        c = autopsy.get("cause") or {}
        if isinstance(c, dict) and c.get("constraint"):
            who = f" of {md_text(c.get('contact'))}" if c.get("contact") else ""
            when = num(c.get("t_s"), ".2f")
            parts.append(
                f"cause: **{md_text(c['constraint'])}**{who}" + (f" from {when} s" if when else "")
            )
    else:
        parts.append("no fall")
    lost = num(autopsy.get("capture_lost_s"), ".2f")
    if lost:
        parts.append(f"capture lost at {lost} s")
    saves = []
    r = autopsy.get("rescue") or {}
    if isinstance(r, dict):
        for key, label, scale, unit in (
            ("step_distance_m", "a step of", 100.0, "cm"),
            ("mu_required", "μ", 1.0, ""),
            ("foot_length_required_m", "foot length", 100.0, "cm"),
            ("foot_width_required_m", "foot width", 100.0, "cm"),
        ):
            v = r.get(key)
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                saves.append(f"{label} {v * scale:.3g}{(' ' + unit) if unit else ''}")
    head = "autopsy: " + " · ".join(parts)
    return head + (" · would have saved it (any one): " + ", ".join(saves) if saves else "")


def unusable_markdown(unusable: Sequence[Any], picked: int) -> str:
    """Markdown: '⚠ N of M frames unusable' and the first ones with their reason (escaped)."""
    if not unusable:
        return ""
    lines = [f"⚠ **{len(unusable)} of {picked} frames unusable** (not played):", ""]
    for u in unusable[:_LIST]:
        lines.append(f"- frame {u.index} (t = {u.t_s:.3f} s): {md_text(u.reason)}")
    if len(unusable) > _LIST:
        lines.append(f"- … and {len(unusable) - _LIST} more")
    return "\n".join(lines)


def cop_edge_segments(c: SurfaceContact, wrench: np.ndarray, tol: float = 0.9) -> np.ndarray:
    """The sole edge(s) the measured CoP is at, as world segments (k, 2, 3).

    The CoP in the contact frame is (−τ_y / f_z, τ_x / f_z) of the wrench about
    the sole centre rotated into the contact frame (eq. 3); an edge is drawn
    when the CoP is within ``1 − tol`` of the half length from it (two at a corner).
    """
    R = c.R_world_contact
    f = R.T @ np.asarray(wrench[:3], float)
    tau = R.T @ np.asarray(wrench[3:6], float)
    if f[2] <= 1e-6:
        return np.zeros((0, 2, 3))
    cop = np.array([-tau[1] / f[2], tau[0] / f[2]])
    x0, x1, y0, y1 = c.cop_box
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    ux = (cop[0] - cx) / max((x1 - x0) / 2, 1e-9)
    uy = (cop[1] - cy) / max((y1 - y0) / 2, 1e-9)
    local = []
    if abs(ux) >= tol:
        xe = x1 if ux > 0 else x0
        local.append([[xe, y0, _LIFT], [xe, y1, _LIFT]])
    if abs(uy) >= tol:
        ye = y1 if uy > 0 else y0
        local.append([[x0, ye, _LIFT], [x1, ye, _LIFT]])
    if not local:  # saturated by the flags but the CoP is not at an edge: the nearest one
        if abs(ux) >= abs(uy):
            xe = x1 if ux > 0 else x0
            local.append([[xe, y0, _LIFT], [xe, y1, _LIFT]])
        else:
            ye = y1 if uy > 0 else y0
            local.append([[x0, ye, _LIFT], [x1, ye, _LIFT]])
    seg = np.asarray(local, float)
    return c.position + seg @ R.T


def _outline(c: Contact) -> np.ndarray:
    if isinstance(c, SurfaceContact):
        p = c.cop_corners_world + _LIFT * c.normal
        return np.stack([p, np.roll(p, -1, axis=0)], axis=1)
    return shapes.ring_segments(c.position, 0.03)


def _cone(c: Contact) -> np.ndarray:
    """Friction-cone edges (8 generators + rim) at the contact, height _CONE_H."""
    R = c.R_world_contact
    mu = c.mu if c.mu is not None else 1.0
    a = np.linspace(0.0, 2 * np.pi, 9)[:-1]
    rim = np.stack([mu * _CONE_H * np.cos(a), mu * _CONE_H * np.sin(a), np.full(8, _CONE_H)], 1)
    rim = c.position + rim @ R.T
    apex = np.repeat(c.position[None], 8, axis=0)
    gens = np.stack([apex, rim], axis=1)
    ring = np.stack([rim, np.roll(rim, -1, axis=0)], axis=1)
    return np.concatenate([gens, ring])


def _twist_ring(c: Contact) -> np.ndarray:
    R = c.R_world_contact
    a = np.linspace(0.0, 1.6 * np.pi, 17)
    r = 0.6 * (c.half_length_x if isinstance(c, SurfaceContact) else 0.05)
    pts = c.position + np.stack([r * np.cos(a), r * np.sin(a), np.full(17, 2 * _LIFT)], 1) @ R.T
    return np.stack([pts[:-1], pts[1:]], axis=1)


def highlight_segments(c: Contact, event: str, wrench: np.ndarray | None) -> np.ndarray:
    """World segments (k, 2, 3) showing the limit ``event`` of contact ``c`` is at."""
    if event == "tilting":
        if isinstance(c, SurfaceContact) and wrench is not None:
            return cop_edge_segments(c, wrench)
        return _outline(c)
    if event == "sliding":
        return _cone(c)
    if event == "twisting":
        return _twist_ring(c)
    return _outline(c)


class CauseView:
    """The saturated contacts' limits and the autopsy's cause at the current frame (3D)."""

    def __init__(self, scene: viser.SceneApi, root: str = "/autopsy") -> None:
        self._scene = scene
        self._root = root
        self._nodes: list[viser.SceneNodeHandle] = []
        self.visible = True
        #: (contact, event, is_cause) drawn at the last :meth:`draw` (for tests).
        self.drawn: list[tuple[str, str, bool]] = []

    def clear(self) -> None:
        """Remove every highlight."""
        for h in self._nodes:
            h.remove()
        self._nodes = []
        self.drawn = []

    def draw(
        self,
        frame: Frame,
        info: Mapping[str, Any],
        t_s: float,
        cause: tuple[str, str, float] | None,
    ) -> None:
        """Highlight this frame's saturated contacts; the cause thick and labelled."""
        self.clear()
        if not self.visible:
            return
        by_name = {c.name: c for c in frame.contacts}
        wrenches = info.get("wrenches") or {}
        states = info.get("contact_states") or []
        todo: list[tuple[str, str, bool]] = []
        cause_event = None
        if cause is not None and t_s >= cause[2] - 1e-9:
            cause_event = FAMILY_EVENT.get(cause[0])
        for s in states:
            name = str(s.get("contact", ""))
            for ev in EVENTS[:3]:
                if flag(s, ev):
                    hit = cause is not None and cause_event == ev and cause[1] == name
                    todo.append((name, ev, hit))
        if cause_event is not None and cause is not None and cause[1] in by_name:
            if not any(t[2] for t in todo):
                todo.append((cause[1], cause_event, True))
        for name, ev, is_cause in todo:
            c = by_name.get(name)
            if c is None:
                continue
            segs = highlight_segments(c, ev, wrenches.get(name))
            if not len(segs):
                continue
            rgb = CAUSE_RGB if is_cause else EVENT_COLORS[ev]
            self._nodes.append(
                self._scene.add_line_segments(
                    f"{self._root}/{len(self._nodes)}",
                    segs.astype(np.float32),
                    colors=rgb,
                    thickness=8.0 if is_cause else 5.0,
                    thickness_units="screen",
                )
            )
            if is_cause and cause is not None:
                self._nodes.append(
                    self._scene.add_label(
                        f"{self._root}/label",
                        f"cause: {cause[0]} of {name} (t = {cause[2]:.2f} s)",
                        position=tuple(segs.reshape(-1, 3).mean(axis=0) + np.array([0, 0, 0.08])),
                        font_screen_scale=0.9,
                    )
                )
            self.drawn.append((name, ev, is_cause))
