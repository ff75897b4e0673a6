"""What-if overrides of a frame and the numbers shown next to the sets.

The paper's fig. 10 made interactive: the vertical eCMP e_z, the torque about
the CoM τ_c and the friction coefficient μ override the frame's (logged or
scenario) values, and every set is recomputed at once. Pure functions, no viser.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ecmp_viz.analysis.limiting import limiting_constraint
from ecmp_viz.geometry import polygon as poly
from ecmp_viz.geometry.constraints import KINDS
from ecmp_viz.geometry.contacts import PointContact
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.geometry.sets import FrameSets
from server.md import md_text

#: Slider ranges (SI): e_z [m], τ_c components [N·m], μ [-].
E_Z_RANGE = (-0.5, 0.3)
TAU_RANGE = (-40.0, 40.0)
MU_RANGE = (0.0, 1.2)
#: Default nominal DCM gain k_nom [1/s] when a scenario gives none (paper: 4 1/s).
DEFAULT_K_NOM = 4.0


@dataclass(frozen=True)
class Overrides:
    """Values replacing the frame's own; ``None`` keeps the frame's value.

    Attributes:
        e_z: height of the horizontal section / vertical eCMP [m].
        tau_c: torque about the CoM (x, y, z) [N·m], world axes.
        mu: friction coefficient applied to every contact that has one (a
            force-closure point contact, ``mu=None``, stays force closure).
    """

    e_z: float | None = None
    tau_c: tuple[float, float, float] | None = None
    mu: float | None = None

    @property
    def active(self) -> bool:
        """Whether any value is overridden."""
        return self.e_z is not None or self.tau_c is not None or self.mu is not None

    def describe(self) -> str:
        """The overridden values in words ("" when none), e.g. "e_z = -0.200 m, μ = 0.30"."""
        parts = []
        if self.e_z is not None:
            parts.append(f"e_z = {self.e_z:+.3f} m")
        if self.tau_c is not None:
            parts.append("τ_c = (" + ", ".join(f"{t:+.1f}" for t in self.tau_c) + ") N·m")
        if self.mu is not None:
            parts.append(f"μ = {self.mu:.2f}")
        return ", ".join(parts)


def frame_mu(frame: Frame) -> float | None:
    """The friction coefficient shown on the μ slider: the first contact's that has one."""
    for c in frame.contacts:
        if c.mu is not None:
            return float(c.mu)
    return None


def apply_overrides(frame: Frame, ov: Overrides) -> Frame:
    """The frame with the overridden values (validated again by :meth:`Frame.replace`)."""
    if not ov.active:
        return frame
    changes: dict[str, object] = {}
    if ov.e_z is not None:
        changes["e_z"] = float(ov.e_z)
    if ov.tau_c is not None:
        changes["tau_c"] = np.asarray(ov.tau_c, dtype=float)
    if ov.mu is not None:
        changes["contacts"] = tuple(
            c if (isinstance(c, PointContact) and c.mu is None) else c.with_mu(float(ov.mu))
            for c in frame.contacts
        )
    return frame.replace(**changes)


def nominal_ecmp(frame: Frame, k_nom: float | None) -> np.ndarray | None:
    """e_nom = e^d + (1 + b k_nom) Δξ, horizontal (eq. 63); None without a DCM state."""
    if frame.dcm is None or frame.dcm_desired is None:
        return None
    e_d = frame.ecmp_desired_or_default
    assert e_d is not None  # dcm_desired is given
    k = DEFAULT_K_NOM if k_nom is None else float(k_nom)
    dxi = (frame.dcm - frame.dcm_desired)[:2]
    return e_d[:2] + (1.0 + frame.b * k) * dxi


@dataclass(frozen=True)
class SetSummary:
    """The numbers of the text panel.

    Attributes:
        areas: area of each set [m²] (``None`` for an absent recovering set).
        unbounded: per set, whether it is unbounded (clipped for display).
        recovering_empty: whether the recovering set is empty (None: no DCM state).
        reference: the point the limiting constraint is judged against [m], (2,):
            the nominal eCMP e_nom (eq. 63) with a DCM state, else the CoM's
            ground projection.
        reference_name: "e_nom" or "CoM".
        limiting: the limiting constraint (``ecmp_viz.analysis.limiting``, the one
            definition of DESIGN.md contract 3): the family active at the point of
            the feasible set nearest the reference.
        distances: signed distance of the reference to each constraint set [m]
            (negative inside), and to the "feasible" set.
        excluded: whether the feasible set excludes the reference point.
        limiting_contact: the contact whose rows limit.
    """

    areas: dict[str, float | None]
    unbounded: dict[str, bool]
    recovering_empty: bool | None
    reference: np.ndarray
    reference_name: str
    limiting: str | None
    distances: dict[str, float]
    excluded: bool
    limiting_contact: str | None = None


def summarize(frame: Frame, sets: FrameSets, k_nom: float | None = None) -> SetSummary:
    """Areas, recovering-set emptiness and the limiting constraint of a frame's sets.

    The limiting constraint is the one (among the frame's constraint list) whose
    polygon excludes the nominal eCMP e_nom = e^d + (1 + b k_nom) Δξ (eq. 63), by
    the largest distance, or, when all contain it, the one whose boundary is
    nearest to it.
    """
    areas: dict[str, float | None] = {}
    for k, v in sets.polygons.items():
        areas[k] = None if v is None else abs(poly.area(v))
    rec = sets.polygons.get("recovering")
    e_nom = nominal_ecmp(frame, k_nom)
    if e_nom is None:
        ref, ref_name = frame.com[:2].copy(), "CoM"
    else:
        ref, ref_name = e_nom, "e_nom"
    kinds = [k for k in KINDS if k in sets.constraints]
    dist: dict[str, float] = {}
    for k in kinds:
        v = sets.polygons[k]
        dist[k] = float("inf") if v is None or len(v) == 0 else poly.signed_distance(ref, v)
    feas = sets.polygons.get("feasible")
    d_feas = float("inf") if feas is None or len(feas) == 0 else poly.signed_distance(ref, feas)
    dist["feasible"] = d_feas
    lim = limiting_constraint(
        frame, ref, constraints=sets.constraints, polygon=None if feas is None else feas
    )
    limiting, excluded = lim.constraint, bool(d_feas > 0.0)
    return SetSummary(
        areas=areas,
        unbounded=dict(sets.unbounded),
        recovering_empty=None if rec is None else len(rec) < 3 or abs(poly.area(rec)) < 1e-12,
        reference=ref,
        reference_name=ref_name,
        limiting=limiting,
        distances=dist,
        excluded=excluded,
        limiting_contact=lim.contact,
    )


def summary_markdown(name: str, frame: Frame, summary: SetSummary, labels: dict[str, str]) -> str:
    """The text panel: current e_z, τ_c, μ, set areas, recovering set, limiting constraint."""
    mu = frame_mu(frame)
    tau = ", ".join(f"{t:+.1f}" for t in frame.tau_c)
    lines = [
        f"**{md_text(name)}**  ",
        f"e_z = {frame.e_z:+.3f} m · τ_c = ({tau}) N·m · μ = "
        + ("—" if mu is None else f"{mu:.2f}"),
        "",
        "| set | area [cm²] |",
        "|---|---:|",
    ]
    for k, label in labels.items():
        a = summary.areas.get(k)
        if a is None:
            cell = "—"
        elif summary.unbounded.get(k):
            cell = "unbounded"
        else:
            cell = f"{a * 1e4:.1f}"
        lines.append(f"| {label} | {cell} |")
    lines.append("")
    if summary.recovering_empty is None:
        lines.append("Recovering set: no DCM state in this frame.  ")
    else:
        lines.append(
            "Recovering set: **empty**  "
            if summary.recovering_empty
            else "Recovering set: non-empty  "
        )
    d = summary.distances.get("feasible", 0.0)
    if not np.isfinite(d):  # e.g. no contact left after a fall: nothing to be limited by
        lines.append("Feasible set: **empty** (no contact wrench can produce any eCMP here)")
    elif summary.limiting is not None:
        verb = "excludes" if summary.excluded else "nearest to"
        label = labels.get(summary.limiting, md_text(summary.limiting))
        if summary.limiting_contact:
            label = f"{label} of {md_text(summary.limiting_contact)}"
        lines.append(
            f"Limiting: **{label}** ({verb} {summary.reference_name} by {abs(d) * 100:.1f} cm)"
        )
    return "\n".join(lines)
