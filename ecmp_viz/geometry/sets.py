"""Feasible, per-constraint and recovering horizontal eCMP sets of a frame.

Implements sec. 3.5 and 4.1/4.3 of the paper for any number of surface and
point contacts: the set of each contact constraint alone (plus unilaterality
and the point contacts' own limits), their intersection under the frame's
constraint list (the *feasible* set), the DCM-error-convergence half-plane
(eqs. 50, 57) and the *recovering* set = feasible ∩ half-plane.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from ecmp_viz.geometry import polygon as poly
from ecmp_viz.geometry.coherent import CoherentProjector
from ecmp_viz.geometry.constraints import KINDS, normalize_kinds
from ecmp_viz.geometry.coplanar import DEFAULT_COPLANAR, CoplanarTolerance, snap_coplanar
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.geometry.projection import ProjectedPolygon, project
from ecmp_viz.geometry.section import DEFAULT_BOX, DEFAULT_TOL
from ecmp_viz.geometry.shadow import project_auto
from ecmp_viz.geometry.wrench import WrenchPolyhedron, build_wrench_polyhedron

Method = Literal["exact", "qp"]


@dataclass(frozen=True)
class HalfPlane:
    """{e : normal · (e − point) > 0} in the horizontal plane (eq. 57)."""

    point: np.ndarray
    normal: np.ndarray

    def contains(self, e: np.ndarray, tol: float = 0.0) -> bool:
        return float(self.normal @ (np.asarray(e) - self.point)) >= -tol


@dataclass(frozen=True)
class FrameSets:
    """All horizontal eCMP sets of one frame (vertices CCW, metres, world).

    Attributes:
        polygons: "cop", "friction", "torsion_upper", "torsion_lower", "feasible"
            → (K, 2) arrays ((0, 2) when empty); "recovering" → array or None when
            the frame has no DCM state.
        unbounded: per polygon, whether it was clipped by the ±box square.
        dcm_halfplane: the convergence half-plane, or None (no DCM state, or Δξ = 0).
        constraints: the kinds intersected into "feasible".
        e_z, tau_c: the section height [m] and torque about the CoM [N·m].
        lp_count: number of support LPs (exact) or QPs (qp) solved.
        snapped: near-coplanar surface contacts were put on their common plane
            before every set was computed (:mod:`~ecmp_viz.geometry.coplanar`).
        unknown: the polygons no method could compute (their entry in
            ``polygons`` is None; not empty, which would mean infeasible).
        fallbacks: per polygon whose fast path failed, the method that answered
            and why (``"reference: ShadowVertexError: ..."``); empty when none did.
    """

    polygons: dict[str, np.ndarray | None]
    unbounded: dict[str, bool]
    dcm_halfplane: HalfPlane | None
    constraints: tuple[str, ...]
    e_z: float
    tau_c: np.ndarray
    lp_count: int = 0
    method: str = "exact"
    extra: dict[str, object] = field(default_factory=dict)
    snapped: bool = False
    unknown: frozenset[str] = frozenset()
    fallbacks: dict[str, str] = field(default_factory=dict)

    def to_json(self) -> dict[str, object]:
        """DESIGN.md contract 1 output of ``ecmp-viz sets``."""
        polys = {
            k: (None if v is None else np.round(v, 12).tolist()) for k, v in self.polygons.items()
        }
        hp = None
        if self.dcm_halfplane is not None:
            hp = {
                "point": self.dcm_halfplane.point.tolist(),
                "normal": self.dcm_halfplane.normal.tolist(),
            }
        return {
            "polygons": polys,
            "unbounded": dict(self.unbounded),
            "dcm_halfplane": hp,
            "e_z": self.e_z,
            "tau_c": self.tau_c.tolist(),
            "snapped": self.snapped,
            "unknown": {k: k in self.unknown for k in self.polygons},
        }


def dcm_halfplane(frame: Frame) -> HalfPlane | None:
    """The DCM-convergence half-plane, or None. Implements eqs. (50), (57).

    V̇ < 0 ⇔ e ∈ {e^d + Δξ + e' | Δξ · e' > 0} (eq. 50, SUPPLEMENT); in the
    horizontal plane the boundary is the line through e^d_xy + Δξ_xy with normal
    Δξ_xy. Returns None without a DCM state or when Δξ_xy = 0 (V̇ = 0 whatever e).
    """
    if frame.dcm is None or frame.dcm_desired is None:
        return None
    e_d = frame.ecmp_desired_or_default
    assert e_d is not None
    dxi = (frame.dcm - frame.dcm_desired)[:2]
    nrm = float(np.linalg.norm(dxi))
    if nrm < 1e-12:
        return None
    return HalfPlane(point=e_d[:2] + dxi, normal=dxi / nrm)


def recovering_set(feasible: np.ndarray, halfplane: HalfPlane | None) -> np.ndarray:
    """feasible ∩ half-plane (sec. 3.5); the feasible set itself when Δξ = 0."""
    if halfplane is None:
        return feasible.copy()
    return poly.clip_halfplane(
        feasible, halfplane.normal, float(halfplane.normal @ halfplane.point)
    )


Backend = Literal["auto", "reference"]


def project_kinds(
    frame: Frame,
    kinds: Iterable[str] | None,
    box: float = DEFAULT_BOX,
    tol: float = DEFAULT_TOL,
    backend: Backend = "auto",
    coplanar: CoplanarTolerance | None = DEFAULT_COPLANAR,
    projector: CoherentProjector | None = None,
    slot: Hashable = None,
) -> ProjectedPolygon:
    """Exact horizontal eCMP set of the frame under the given constraint kinds.

    Args:
        frame: the frame.
        kinds: constraint kinds (None: all four).
        box: half-width of the clipping square [m].
        tol: exactness tolerance [m].
        backend: "auto" = the shadow-vertex simplex (falling back to the chain of
            :mod:`~ecmp_viz.geometry.fallback` on a numeric failure); "reference" =
            support-LP expansion with HiGHS.
        coplanar: near-coplanar snapping of the surface contacts (None: off), as in
            :func:`compute_sets`.
        projector, slot: coherent projections (see :func:`project_polyhedron`).
    """
    frame, _ = snap_coplanar(frame, coplanar)
    P = build_wrench_polyhedron(frame, kinds)
    return project_polyhedron(
        frame, P, box=box, tol=tol, backend=backend, projector=projector, slot=slot
    )


def project_polyhedron(
    frame: Frame,
    P: WrenchPolyhedron,
    box: float = DEFAULT_BOX,
    tol: float = DEFAULT_TOL,
    backend: Backend = "auto",
    projector: CoherentProjector | None = None,
    slot: Hashable = None,
) -> ProjectedPolygon:
    """Exact horizontal eCMP set of an already built (possibly restricted) polyhedron.

    ``backend="auto"`` never raises on a numeric failure (see :func:`project_auto`);
    ``"reference"`` is the bare HiGHS expansion and raises ``SolverError`` when it fails.
    With a ``projector`` (auto backend), the walk of the same ``slot`` in the previous
    frame is replayed when its certificate holds
    (:mod:`~ecmp_viz.geometry.coherent`; the same polygon to rounding).
    """
    if not frame.contacts:
        return ProjectedPolygon(vertices=poly.empty(), unbounded=False)
    sec = P.section(frame.com[:2], box)
    if backend == "reference":
        return project(sec, tol=tol)
    if backend != "auto":
        raise ValueError(f"unknown backend {backend!r}; valid: auto, reference")
    if projector is not None:
        key = (slot, tuple(c.name for c in frame.contacts))
        return projector.project(key, sec, tol)
    return project_auto(sec, tol=tol)


def compute_sets(
    frame: Frame,
    constraints: Iterable[str] | None = None,
    method: Method = "exact",
    directions: int = 72,
    box: float = DEFAULT_BOX,
    backend: Backend = "auto",
    coplanar: CoplanarTolerance | None = DEFAULT_COPLANAR,
    projector: CoherentProjector | None = None,
    slot: Hashable = None,
    polyhedron: WrenchPolyhedron | None = None,
    recovering: bool = True,
    per_kind: bool = True,
) -> FrameSets:
    """Every horizontal eCMP set of a frame at its (e_z, τ_c).

    Args:
        frame: the frame.
        constraints: kinds intersected into "feasible" (default: all four).
        method: "exact" (support-LP expansion, exact to 1e-9 m) or "qp" (the
            paper's QP, eq. 61, sampled over ``directions`` directions; the polygon
            is the hull of the boundary points found, an inner approximation).
        directions: number of directions for the QP method.
        box: half-width of the clipping square for unbounded sets [m].
        backend: exact-method backend (see :func:`project_kinds`).
        coplanar: surface contacts within these tolerances of a common plane
            (default 1°, 1 mm) are put on it for every set of the frame
            (:func:`~ecmp_viz.geometry.coplanar.snap_coplanar`); None: off.
        projector, slot: coherent projections of a frame sequence (exact method, auto
            backend; see :func:`project_polyhedron`); each set is slot ``(slot, name)``.
        polyhedron: ``build_wrench_polyhedron`` of the frame after snapping (all
            kinds), when the caller has it already (exact method).
        recovering: compute the recovering set (False: its entry is None, e.g. when
            the caller clips another feasible set; ``dcm_halfplane`` is still given).
        per_kind: compute the four per-constraint sets (False: ``polygons`` has no
            entry for them; the analysis at every frame of a 1 kHz log keeps them at
            ``PER_KIND_MAX_HZ``, :mod:`ecmp_viz.pipeline.analyze`).

    Returns:
        A :class:`FrameSets`; an infeasible set is an empty polygon, never an error.
        The exact method never raises on a numeric failure: a set that no method
        of the fallback chain computes is None and listed in ``unknown``.

    Raises:
        SolverError: ``method="qp"`` only, when Clarabel fails on the QP of eq. (61).
    """
    kinds = normalize_kinds(constraints)
    frame, snapped = snap_coplanar(frame, coplanar)
    if method == "exact":
        full = build_wrench_polyhedron(frame, None) if polyhedron is None else polyhedron
        solve = lambda ks: project_polyhedron(  # noqa: E731
            frame,
            full.restricted(ks),
            box=box,
            backend=backend,
            projector=projector,
            slot=(slot, ks),
        )
    elif method == "qp":
        from ecmp_viz.geometry.qp import qp_polygon

        solve = lambda ks: qp_polygon(frame, ks, directions=directions, box=box)  # noqa: E731
    else:
        raise ValueError(f"unknown method {method!r}; valid: exact, qp")
    polygons: dict[str, np.ndarray | None] = {}
    unbounded: dict[str, bool] = {}
    unknown: set[str] = set()
    fallbacks: dict[str, str] = {}
    count = 0
    for name, ks in [(k, (k,)) for k in KINDS if per_kind] + [("feasible", kinds)]:
        r = solve(ks)
        polygons[name], unbounded[name] = r.vertices, r.unbounded
        count += r.lp_count
        reason = getattr(r, "fallback_reason", None)
        if reason is not None:
            fallbacks[name] = f"{getattr(r, 'method', '?')}: {reason}"
        if r.unknown:
            polygons[name] = None
            unknown.add(name)
    hp = dcm_halfplane(frame)
    if frame.has_dcm and "feasible" in unknown:
        polygons["recovering"] = None
        unbounded["recovering"] = False
        unknown.add("recovering")
    elif frame.has_dcm and recovering:
        polygons["recovering"] = recovering_set(polygons["feasible"], hp)  # type: ignore[arg-type]
        unbounded["recovering"] = unbounded["feasible"]
    else:
        polygons["recovering"] = None
        unbounded["recovering"] = False
    return FrameSets(
        polygons=polygons,
        unbounded=unbounded,
        dcm_halfplane=hp,
        constraints=kinds,
        e_z=frame.e_z,
        tau_c=frame.tau_c.copy(),
        lp_count=count,
        method=method,
        snapped=snapped,
        unknown=frozenset(unknown),
        fallbacks=fallbacks,
    )
