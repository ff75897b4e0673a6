"""Per-frame analysis: the sets of one logged instant and what limited the robot.

A pure function of one frame (DESIGN.md: batches parallelise trivially):

- the realised eCMP, e_z and τ_c, from the measured contact wrenches (eqs. 58-59)
  or, without wrenches, from the CoM acceleration (eq. 17);
- the **ankle set**: the feasible set at the (e_z, τ_c) the law commanded (sec. 5.1.1):
  the law's own values when logged (``controller.law``), else the logged command
  (:func:`ecmp_viz.analysis.ankle_section.ankle_section`, the one definition;
  ``FrameAnalysis.ankle_section_source`` says which);
- the **modulated set**: every per-constraint set and their intersection at the
  realised (e_z, τ_c) — what the robot actually had available;
- the recovering set (feasible ∩ DCM half-plane, eq. 57);
- whether the realised eCMP lay in the modulated feasible set;
- the **limiting constraint** (:func:`ecmp_viz.analysis.limiting.limiting_constraint`,
  the one definition): family and contact active at the point of the feasible
  set nearest the probe (e_nom of eq. 63 when logged, else the DCM ξ);
- the **capture margins** (:mod:`ecmp_viz.analysis.capture`): signed distance of
  ξ_xy to the ankle set (e_z = 0 above the ground under the feet, τ_c = 0) and to
  the modulated set, positive inside;
- the strategy phase: the controller's when logged, otherwise inferred
  (per frame here; :mod:`ecmp_viz.analysis.robust` adds hysteresis over the log).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ecmp_viz.analysis.ankle_section import AnkleSection, SectionSource, ankle_section
from ecmp_viz.analysis.capture import ankle_height, at_section, margin_in_polygon
from ecmp_viz.analysis.limiting import Limiting, limiting_constraint
from ecmp_viz.geometry.coherent import CoherentProjector
from ecmp_viz.geometry.constraints import KINDS
from ecmp_viz.geometry.coplanar import DEFAULT_COPLANAR, snap_coplanar
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.geometry.sets import (
    HalfPlane,
    compute_sets,
    project_polyhedron,
    recovering_set,
)
from ecmp_viz.geometry.wrench import (
    WrenchPolyhedron,
    build_wrench_polyhedron,
    com_wrench_matrix,
)
from ecmp_viz.spatial import GRAVITY_MPS2

#: |τ_c| above which an un-instrumented log is said to use the hip strategy [N·m].
HIP_TORQUE_NM = 5.0
#: e_z below which an un-instrumented log is said to use height variation [m].
HEIGHT_E_Z_M = -0.02
#: Distance to the feasible boundary below which the ankle strategy counts as saturated [m].
SATURATION_M = 0.005
#: Tolerance for "the realised eCMP lies in the feasible set" (soft contacts) [m].
INSIDE_TOL_M = 0.002

PHASES = ("nominal", "ankle_saturated", "hip_height", "step_adjusting", "step_saturated", "flight")


@dataclass(frozen=True)
class ControllerInfo:
    """What the analysis reads of the controller channel (all optional).

    ``e_z_law`` / ``tau_c_law``: the law's own e_z, τ_c (``controller.law``, schema 1.2);
    ``e_z_cmd`` / ``tau_c_cmd`` the logged (realised) command. The ankle set is at
    :attr:`ankle_section`.
    """

    e_nom_xy: np.ndarray | None = None
    e_cmd_xy: np.ndarray | None = None
    e_z_cmd: float | None = None
    tau_c_cmd: np.ndarray | None = None
    phase: str | None = None
    k_nom: float | None = None
    e_z_law: float | None = None
    tau_c_law: np.ndarray | None = None

    @property
    def ankle_section(self) -> AnkleSection | None:
        """The ankle set's (e_z, τ_c): the law's when logged, else the commanded ones;
        None without a commanded e_z and τ_c."""
        if self.e_z_cmd is None or self.tau_c_cmd is None:
            return None
        return ankle_section(self.e_z_cmd, self.tau_c_cmd, self.e_z_law, self.tau_c_law)


@dataclass(frozen=True)
class FrameInput:
    """One instant: the geometric frame (realised e_z/τ_c are derived, not read from it).

    Attributes:
        t_ns: time [ns].
        frame: mass, CoM, b, the active contacts, DCM state (its e_z/τ_c are ignored).
        wrenches: per contact of ``frame.contacts``, the measured wrench
            (world-aligned, at the contact position; 6 or 3 entries) or None.
        com_acc: CoM acceleration [m/s²] used when no wrench is measured.
        controller: logged controller internals, or None.
        new_contact: a contact became active at this instant (a step).
        dcm: the measured DCM ξ [m] (3,), also when the log has no desired DCM
            (``frame.dcm`` needs one); None: ``frame.dcm``.
    """

    t_ns: int
    frame: Frame
    wrenches: tuple[np.ndarray | None, ...] = ()
    com_acc: np.ndarray | None = None
    controller: ControllerInfo | None = None
    new_contact: bool = False
    dcm: np.ndarray | None = None

    @property
    def xi(self) -> np.ndarray | None:
        """The measured DCM ξ [m], or None."""
        return self.dcm if self.dcm is not None else self.frame.dcm


@dataclass(frozen=True)
class FrameAnalysis:
    """The result for one frame (polygons CCW (K, 2) in metres, world).

    Attributes:
        e_real, tau_real: realised eCMP [m] and τ_c [N·m] (None when unknown).
        per_kind: the four per-constraint polygons (ankle set's when commanded values
            are logged, else the modulated set's); empty when not computed
            (``analyze_frame(per_kind=False)``).
        feasible: the modulated feasible set (realised e_z, τ_c).
        ankle: the ankle set (the law's e_z, τ_c, else the commanded ones), or None.
        ankle_section_source: where the ankle set's section came from: ``"law"``
            (``controller.law``), ``"commanded"`` (the logged command), or None (no
            ankle set).
        recovering: modulated feasible ∩ DCM half-plane, or None without a DCM state.
        in_feasible: whether e_real lies in ``feasible`` (within INSIDE_TOL_M).
        feasible_distance: signed distance of e_real to ``feasible`` [m].
        limiting: the limiting constraint kind; limiting_distance the probe's signed
            distance to the feasible set, positive OUTSIDE (kept for compatibility;
            ``limiting_info.margin_m`` is its negative).
        probe: the point tested for the limiting constraint (e_nom, else ξ, else e_real).
        dcm_error: |Δξ_xy| [m].
        limiting_info: the full :class:`~ecmp_viz.analysis.limiting.Limiting` (contact,
            margin, active rows).
        capture_margin_ankle, capture_margin_modulated: signed distance of ξ_xy to the
            ankle set (e_z = 0, τ_c = 0) and to ``feasible`` [m], positive inside.
        xi: the measured DCM ξ [m] or None.
        dcm_line: the DCM-convergence half-plane (eq. 57; its boundary is the line
            V̇ = 0), or None without a desired DCM or when Δξ = 0.
        per_kind_section: (e_z [m], τ_c [N·m]) of the per-constraint sets: the frame
            at this section gives them (``compute_sets``), also when not computed here.
    """

    t_ns: int
    e_real: np.ndarray | None
    tau_real: np.ndarray | None
    per_kind: dict[str, np.ndarray]
    feasible: np.ndarray
    ankle: np.ndarray | None
    recovering: np.ndarray | None
    in_feasible: bool | None
    feasible_distance: float | None
    limiting: str | None
    limiting_distance: float | None
    phase: str
    probe: np.ndarray | None
    dcm_error: float | None
    extra: dict[str, object] = field(default_factory=dict)
    limiting_info: Limiting = field(default_factory=Limiting)
    capture_margin_ankle: float | None = None
    capture_margin_modulated: float | None = None
    xi: np.ndarray | None = None
    dcm_line: HalfPlane | None = None
    per_kind_section: tuple[float, np.ndarray] | None = None
    ankle_section_source: SectionSource | None = None


def realised_ecmp(inp: FrameInput) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(e, τ_c) realised at this instant, from measured wrenches or the CoM acceleration.

    With wrenches: f = Σ f_i, e = x − (b²/m) f (eq. 58), τ_c = Σ f_i × (x − x_i) + τ_i
    (eq. 59). Without: e = x − b² (ẍ − g) (eq. 17), τ_c unknown (None).
    """
    fr = inp.frame
    k = fr.b**2 / fr.mass
    if (
        fr.contacts
        and len(inp.wrenches) == len(fr.contacts)
        and all(w is not None for w in inp.wrenches)
    ):
        w = np.concatenate(
            [np.asarray(x, float)[: c.wrench_dim] for x, c in zip(inp.wrenches, fr.contacts)]
        )
        G = com_wrench_matrix(fr)
        F = G @ w
        return fr.com - k * F[:3], F[3:]
    if inp.com_acc is not None:
        g = np.array([0.0, 0.0, -GRAVITY_MPS2])
        return fr.com - fr.b**2 * (np.asarray(inp.com_acc, float) - g), None
    return None, None


def _probe(inp: FrameInput, e_real: np.ndarray | None) -> np.ndarray | None:
    """The probe of the limiting constraint (DESIGN.md contract 3).

    e_nom when a controller is logged (or computed by eq. 63 from a desired DCM),
    else the DCM ξ, else (neither) the realised eCMP.
    """
    ctl, fr = inp.controller, inp.frame
    if ctl is not None and ctl.e_nom_xy is not None:
        return np.asarray(ctl.e_nom_xy, float)
    e_d = fr.ecmp_desired_or_default
    if fr.dcm is not None and fr.dcm_desired is not None and e_d is not None:
        k_nom = ctl.k_nom if ctl is not None and ctl.k_nom is not None else 4.0
        return e_d[:2] + (1.0 + fr.b * k_nom) * (fr.dcm - fr.dcm_desired)[:2]
    if inp.xi is not None:
        return np.asarray(inp.xi, float)[:2]
    return None if e_real is None else e_real[:2]


def _signed_distance(p: np.ndarray, polygon: np.ndarray) -> float:
    """``polygon.signed_distance`` (negative inside), vectorised over the edges."""
    m = margin_in_polygon(polygon, p)
    return float("inf") if m is None else -m


def _infer_phase(inp: FrameInput, e_real, tau_real, feasible: np.ndarray) -> str:
    if not inp.frame.contacts:
        return "flight"
    if inp.new_contact:
        return "step_adjusting"
    if tau_real is not None and np.linalg.norm(tau_real) > HIP_TORQUE_NM:
        return "hip_height"
    if e_real is not None and e_real[2] < HEIGHT_E_Z_M:
        return "hip_height"
    if e_real is not None and len(feasible) >= 3:
        if _signed_distance(e_real[:2], feasible) > -SATURATION_M:
            return "ankle_saturated"
    return "nominal"


def _poly(p: np.ndarray | None) -> np.ndarray:
    return np.zeros((0, 2)) if p is None else p


def analyze_frame(
    inp: FrameInput,
    constraints: tuple[str, ...] | None = None,
    autopsy: bool = True,
    projector: CoherentProjector | None = None,
    per_kind: bool = True,
) -> FrameAnalysis:
    """Analyse one frame (see the module docstring).

    ``autopsy=False`` leaves out the limiting constraint and the capture margins
    (the benchmark's baseline, ``benchmarks/autopsy.py``). ``projector``: the frames
    of a sequence analysed in order share it, and each set replays the previous
    frame's walk when its certificate holds (:mod:`~ecmp_viz.geometry.coherent`:
    the same polygons to rounding, without the pivots).

    The per-constraint polygons are those of the ankle set (``ControllerInfo.ankle_section``:
    the law's e_z, τ_c, else the commanded ones) when the controller is logged, else of
    the modulated set (realised e_z, τ_c); both combined sets are always computed.
    Six exact projections per frame. ``per_kind=False`` leaves the four per-constraint
    ones out (``per_kind`` is then empty; ``per_kind_section`` still says at which
    (e_z, τ_c) they would be).
    """
    fr = inp.frame
    e_real, tau_real = realised_ecmp(inp)
    e_z_mod = float(e_real[2]) if e_real is not None else fr.e_z
    tau_mod = tau_real if tau_real is not None else fr.tau_c
    mod_frame = fr.replace(e_z=e_z_mod, tau_c=tau_mod)
    ctl = inp.controller
    sec = None if ctl is None else ctl.ankle_section
    ankle: np.ndarray | None
    recovering: np.ndarray | None
    ref_frame = mod_frame
    P_ref_full: WrenchPolyhedron | None = None
    if sec is not None:
        ref_frame = fr.replace(e_z=sec.e_z, tau_c=sec.tau_c)
        # One polyhedron for both sections (only d of eqs. 58-59 differs), built on the
        # snapped contacts as compute_sets and project_kinds would build it.
        ref_s, snapped = snap_coplanar(ref_frame, DEFAULT_COPLANAR)
        full = build_wrench_polyhedron(ref_s)
        ref = compute_sets(  # the recovering set clips the modulated set (below)
            ref_frame,
            constraints=constraints,
            projector=projector,
            slot="ref",
            polyhedron=full,
            recovering=False,
            per_kind=per_kind,
        )
        ankle = _poly(ref.polygons["feasible"])
        mod_s = mod_frame.replace(contacts=ref_s.contacts) if snapped else mod_frame
        P_mod = at_section(full, mod_s, e_z_mod, tau_mod).restricted(constraints)
        feasible = project_polyhedron(mod_s, P_mod, projector=projector, slot="mod").vertices
        if not snapped:
            P_ref_full = full
        recovering = None
        if ref.dcm_halfplane is not None or fr.has_dcm:
            recovering = recovering_set(feasible, ref.dcm_halfplane)
    else:
        mod_s, snapped = snap_coplanar(mod_frame, DEFAULT_COPLANAR)
        full = build_wrench_polyhedron(mod_s)
        ref = compute_sets(
            mod_frame,
            constraints=constraints,
            projector=projector,
            slot="mod",
            polyhedron=full,
            per_kind=per_kind,
        )
        if not snapped:
            P_ref_full = full
        ankle = None
        feasible = _poly(ref.polygons["feasible"])
        recovering = ref.polygons.get("recovering")
    kind_sets = {k: _poly(ref.polygons[k]) for k in KINDS} if per_kind else {}
    in_feasible = dist = None
    if e_real is not None and fr.contacts:
        dist = _signed_distance(e_real[:2], feasible) if len(feasible) else float("inf")
        in_feasible = bool(dist <= INSIDE_TOL_M)
    probe = _probe(inp, e_real)
    lim = Limiting()
    P_ref = None
    if autopsy and fr.contacts:  # unsnapped (as the limiting LP has always used)
        P_ref = (
            P_ref_full.restricted(constraints)
            if P_ref_full is not None
            else build_wrench_polyhedron(ref_frame, constraints)
        )
    if P_ref is not None and probe is not None:
        lim = limiting_constraint(
            ref_frame,
            probe,
            constraints=constraints,
            polygon=ankle if ankle is not None else feasible,
            polyhedron=P_ref,
            highs=None if projector is None else projector.limiting_highs(),
        )
    cap_ankle = cap_mod = None
    xi = None if inp.xi is None else np.asarray(inp.xi, float)
    if P_ref is not None and xi is not None:
        z_a = ankle_height(fr)
        at_rest = abs(ref_frame.e_z - z_a) < 1e-9 and not np.any(ref_frame.tau_c)
        ankle0 = (ankle if ankle is not None else feasible) if at_rest else None
        if ankle0 is None:  # the same rows, other equalities (e_z = ground, τ_c = 0)
            P_a = at_section(P_ref, ref_frame, z_a, np.zeros(3))
            fr_a = ref_frame.replace(e_z=z_a, tau_c=np.zeros(3))
            ankle0 = project_polyhedron(fr_a, P_a, projector=projector, slot="capture").vertices
        cap_ankle = margin_in_polygon(ankle0, xi)
        cap_mod = margin_in_polygon(feasible, xi)
    phase = (
        ctl.phase
        if ctl is not None and ctl.phase
        else _infer_phase(inp, e_real, tau_real, feasible)
    )
    dcm_err = None
    if fr.dcm is not None and fr.dcm_desired is not None:
        dcm_err = float(np.linalg.norm((fr.dcm - fr.dcm_desired)[:2]))
    return FrameAnalysis(
        t_ns=int(inp.t_ns),
        e_real=e_real,
        tau_real=tau_real,
        per_kind=kind_sets,
        feasible=feasible,
        ankle=ankle,
        recovering=recovering,
        in_feasible=in_feasible,
        feasible_distance=dist,
        limiting=lim.constraint,
        limiting_distance=None if lim.margin_m is None else -float(lim.margin_m),
        phase=phase,
        probe=probe,
        dcm_error=dcm_err,
        limiting_info=lim,
        capture_margin_ankle=cap_ankle,
        capture_margin_modulated=cap_mod,
        xi=xi,
        dcm_line=ref.dcm_halfplane,
        per_kind_section=(float(ref_frame.e_z), np.asarray(ref_frame.tau_c, float).copy()),
        ankle_section_source=None if sec is None else sec.source,
    )
