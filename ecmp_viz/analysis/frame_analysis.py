"""Per-frame analysis: the sets of one logged instant and what limited the robot.

A pure function of one frame (DESIGN.md: batches parallelise trivially):

- the realised eCMP, e_z and τ_c, from the measured contact wrenches (eqs. 58-59)
  or, without wrenches, from the CoM acceleration (eq. 17);
- the **ankle set**: the feasible set at the commanded (e_z, τ_c) (sec. 5.1.1);
- the **modulated set**: every per-constraint set and their intersection at the
  realised (e_z, τ_c) — what the robot actually had available;
- the recovering set (feasible ∩ DCM half-plane, eq. 57);
- whether the realised eCMP lay in the modulated feasible set;
- the **limiting constraint**: the kind whose set excludes the probe eCMP (the
  nominal eCMP of eq. 63 when known) by the largest distance, or, when none
  excludes it, whose boundary is nearest;
- the strategy phase: the controller's when logged, otherwise inferred.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ecmp_viz.geometry import polygon as poly
from ecmp_viz.geometry.constraints import KINDS
from ecmp_viz.geometry.frame import GRAVITY, Frame
from ecmp_viz.geometry.sets import compute_sets, project_kinds, recovering_set
from ecmp_viz.geometry.wrench import com_wrench_matrix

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
    """What the analysis reads of the controller channel (all optional)."""

    e_nom_xy: np.ndarray | None = None
    e_cmd_xy: np.ndarray | None = None
    e_z_cmd: float | None = None
    tau_c_cmd: np.ndarray | None = None
    phase: str | None = None
    k_nom: float | None = None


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
    """

    t_ns: int
    frame: Frame
    wrenches: tuple[np.ndarray | None, ...] = ()
    com_acc: np.ndarray | None = None
    controller: ControllerInfo | None = None
    new_contact: bool = False


@dataclass(frozen=True)
class FrameAnalysis:
    """The result for one frame (polygons CCW (K, 2) in metres, world).

    Attributes:
        e_real, tau_real: realised eCMP [m] and τ_c [N·m] (None when unknown).
        per_kind: the four per-constraint polygons (ankle set's when commanded values
            are logged, else the modulated set's).
        feasible: the modulated feasible set (realised e_z, τ_c).
        ankle: the ankle set (commanded e_z, τ_c), or None.
        recovering: modulated feasible ∩ DCM half-plane, or None without a DCM state.
        in_feasible: whether e_real lies in ``feasible`` (within INSIDE_TOL_M).
        feasible_distance: signed distance of e_real to ``feasible`` [m].
        limiting: the limiting constraint kind; limiting_distance its signed distance.
        probe: the eCMP that was tested for the limiting constraint.
        dcm_error: |Δξ_xy| [m].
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
        g = np.array([0.0, 0.0, -GRAVITY])
        return fr.com - fr.b**2 * (np.asarray(inp.com_acc, float) - g), None
    return None, None


def _probe(inp: FrameInput, e_real: np.ndarray | None) -> np.ndarray | None:
    """The eCMP the robot wanted: e_nom (logged or from eq. 63), else the realised one."""
    ctl, fr = inp.controller, inp.frame
    if ctl is not None and ctl.e_nom_xy is not None:
        return np.asarray(ctl.e_nom_xy, float)
    e_d = fr.ecmp_desired_or_default
    if fr.dcm is not None and fr.dcm_desired is not None and e_d is not None:
        k_nom = ctl.k_nom if ctl is not None and ctl.k_nom is not None else 4.0
        return e_d[:2] + (1.0 + fr.b * k_nom) * (fr.dcm - fr.dcm_desired)[:2]
    return None if e_real is None else e_real[:2]


def limiting_constraint(
    polygons: dict[str, np.ndarray], probe: np.ndarray
) -> tuple[str | None, float | None]:
    """The kind that excludes ``probe`` the most, else the one with the nearest boundary.

    Returns:
        (kind, signed distance [m], positive outside), or (None, None) when every
        per-constraint set is empty or missing.
    """
    best, best_d = None, None
    for k in KINDS:
        p = polygons.get(k)
        if p is None or len(p) == 0:
            continue
        d = poly.signed_distance(probe, p)
        if best_d is None:
            best, best_d = k, d
            continue
        if (d > 0 or best_d > 0) and d > best_d:
            best, best_d = k, d
        elif d <= 0 and best_d <= 0 and d > best_d:  # nearer boundary (less negative)
            best, best_d = k, d
    return best, best_d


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
        if poly.signed_distance(e_real[:2], feasible) > -SATURATION_M:
            return "ankle_saturated"
    return "nominal"


def _poly(p: np.ndarray | None) -> np.ndarray:
    return np.zeros((0, 2)) if p is None else p


def analyze_frame(inp: FrameInput, constraints: tuple[str, ...] | None = None) -> FrameAnalysis:
    """Analyse one frame (see the module docstring).

    The per-constraint polygons are those of the ankle set (commanded e_z, τ_c)
    when the controller is logged, else of the modulated set (realised e_z, τ_c);
    both combined sets are always computed. Six exact projections per frame.
    """
    fr = inp.frame
    e_real, tau_real = realised_ecmp(inp)
    e_z_mod = float(e_real[2]) if e_real is not None else fr.e_z
    tau_mod = tau_real if tau_real is not None else fr.tau_c
    mod_frame = fr.replace(e_z=e_z_mod, tau_c=tau_mod)
    ctl = inp.controller
    e_z_cmd = None if ctl is None else ctl.e_z_cmd
    tau_cmd = None if ctl is None else ctl.tau_c_cmd
    ankle: np.ndarray | None
    recovering: np.ndarray | None
    if e_z_cmd is not None and tau_cmd is not None:
        ref_frame = fr.replace(e_z=float(e_z_cmd), tau_c=np.asarray(tau_cmd, float))
        ref = compute_sets(ref_frame, constraints=constraints)
        ankle = _poly(ref.polygons["feasible"])
        feasible = project_kinds(mod_frame, constraints).vertices
        recovering = None
        if ref.dcm_halfplane is not None or fr.has_dcm:
            recovering = recovering_set(feasible, ref.dcm_halfplane)
    else:
        ref = compute_sets(mod_frame, constraints=constraints)
        ankle = None
        feasible = _poly(ref.polygons["feasible"])
        recovering = ref.polygons.get("recovering")
    per_kind = {k: _poly(ref.polygons[k]) for k in KINDS}
    in_feasible = dist = None
    if e_real is not None and fr.contacts:
        dist = float(poly.signed_distance(e_real[:2], feasible)) if len(feasible) else float("inf")
        in_feasible = bool(dist <= INSIDE_TOL_M)
    probe = _probe(inp, e_real)
    limiting, lim_d = (None, None)
    if probe is not None and fr.contacts:
        limiting, lim_d = limiting_constraint(per_kind, probe)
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
        per_kind=per_kind,
        feasible=feasible,
        ankle=ankle,
        recovering=recovering,
        in_feasible=in_feasible,
        feasible_distance=dist,
        limiting=limiting,
        limiting_distance=None if lim_d is None else float(lim_d),
        phase=phase,
        probe=probe,
        dcm_error=dcm_err,
    )
