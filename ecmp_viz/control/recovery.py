"""Push-recovery law for the ankle, hip and height-variation strategies (paper sec. 5.1).

One tick of Algorithm 1: the nominal eCMP (eq. 63), the ankle eCMP from the
ankle QP (eqs. 64–65), the convergence rates V̇ (eqs. 49, 67, 68), the
hip/height offset (eq. 72) and the commanded eCMP (eq. 74), with the
vertical component ``e_z_cmd = e_z_nom`` of eq. (22). Horizontal vectors are
(2,) arrays [m]; V̇ is in m²/s.

Phases (Fig. 16): ``nominal`` (the ankle QP reaches e_nom; e_cmd = e_nom),
``ankle_saturated`` (e_nom is outside the ankle set but e_ankle still gives
V̇ ≤ V̇_hhv; e_cmd = e_ankle), ``hip_height`` (e_cmd = e_ankle + Δe_hhv,
V̇_cmd = V̇_hhv). With the hip/height strategies disabled the third case
commands e_ankle too and keeps the phase ``ankle_saturated``.

Δξ → 0: below ``small_error_m`` the direction of Δξ is undefined; the law
then drops the orthogonal task, commands e_nom = e^d when the ankle QP
reaches it, and sets Δe_hhv = 0 (eq. 72's ratio is bounded but
direction-dependent there).

A failed ankle QP never raises: the tick commands e_nom clipped into the
fallback polygon (the support polygon of the contacts' CoP areas, or the
caller's last feasible polygon) and reports ``fallback=True``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ecmp_viz.control.ankle_qp import (
    AnkleQp,
    AnkleQpResult,
    orthogonal_direction,
)
from ecmp_viz.control.dcm import (
    dcm_tracking_ecmp,
    force_from_ecmp,
    lyapunov_rate,
    lyapunov_rate_of_gain,
)
from ecmp_viz.errors import EcmpVizError, ScenarioError
from ecmp_viz.geometry import polygon as poly
from ecmp_viz.geometry.contacts import Contact, SurfaceContact
from ecmp_viz.scenario import Scenario, scenario_from_dict

#: ``np.add.reduce`` without the ``ndarray.sum`` wrapper (finite tests of the hot path).
_add = np.add.reduce

FloatArray = NDArray[np.float64]
Phase = Literal["nominal", "ankle_saturated", "hip_height"]


class RecoveryError(EcmpVizError, ValueError):
    """Bad input or gains of the recovery law."""

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        super().__init__(f"{field!r}: {message}")


@dataclass(frozen=True)
class RecoveryGains:
    """Gains and switches of the law.

    Attributes:
        k_nom_per_s: k_ξ,nom of eq. (63) [1/s] (paper: 4 1/s).
        k_hhv_per_s: k_ξ,hhv of eq. (68) [1/s] (paper: 1 balancing, 0.1 walking).
        hhv_enabled: hip/height-variation strategies on (False: e_cmd stays at e_ankle).
        nominal_tol_m: |e_ankle − e_nom| below which the ankle QP "reaches" e_nom
            (V̇_ankle = V̇_nom of eq. 74). The ankle QP returns e_nom exactly when
            it is feasible (``AnkleQp(snap_m=...)``), so this only absorbs rounding.
        small_error_m: |Δξ_xy| below which Δξ is treated as zero.
    """

    k_nom_per_s: float = 4.0
    k_hhv_per_s: float = 1.0
    hhv_enabled: bool = True
    nominal_tol_m: float = 1e-9
    small_error_m: float = 1e-9

    def __post_init__(self) -> None:
        for name in ("k_nom_per_s", "k_hhv_per_s", "nominal_tol_m", "small_error_m"):
            v = float(getattr(self, name))
            if not math.isfinite(v) or v < 0.0:
                raise RecoveryError(name, f"must be finite and >= 0, got {v!r}")
            object.__setattr__(self, name, v)
        if self.k_nom_per_s <= 0.0:
            raise RecoveryError("k_nom_per_s", "must be > 0")


@dataclass(frozen=True, slots=True)
class RecoveryCommand:
    """Result of one tick of the law.

    Attributes:
        e_nom: nominal eCMP (3,) (eq. 63 horizontally, eq. 22 vertically) [m].
        e_ankle_xy: ankle eCMP (2,) (eq. 65) [m].
        delta_e_hhv_xy: hip/height offset (2,) actually applied (eq. 72) [m].
        e_cmd: commanded eCMP (3,) (eq. 74, e_z_cmd) [m].
        force_cmd_n: commanded CoM force (eq. 16) [N].
        vdot_nom, vdot_ankle, vdot_hhv, vdot_cmd: V̇ [m²/s] (eqs. 49, 67, 68).
        phase: strategy phase of the tick.
        fallback: the ankle QP failed and the safe command was used.
        ankle: the ankle QP result.
    """

    e_nom: FloatArray
    e_ankle_xy: FloatArray
    delta_e_hhv_xy: FloatArray
    e_cmd: FloatArray
    force_cmd_n: FloatArray
    vdot_nom: float
    vdot_ankle: float
    vdot_hhv: float
    vdot_cmd: float
    phase: Phase
    fallback: bool
    ankle: AnkleQpResult

    def to_json(self) -> dict[str, object]:
        """DESIGN.md contract 1 output of ``ecmp-viz recover``."""
        return {
            "e_nom": [float(v) for v in self.e_nom[:2]],
            "e_ankle": [float(v) for v in self.e_ankle_xy],
            "e_cmd": [float(v) for v in self.e_cmd[:2]],
            "vdot": {
                "nom": float(self.vdot_nom),
                "ankle": float(self.vdot_ankle),
                "hhv": float(self.vdot_hhv),
                "cmd": float(self.vdot_cmd),
            },
            "phase": self.phase,
        }


# -- the scalar pieces ----------------------------------------------------------
def nominal_ecmp_xy(
    e_desired_xy: ArrayLike, delta_dcm_xy: ArrayLike, b_s: float, k_nom_per_s: float
) -> FloatArray:
    """``e_nom = e^d + (1 + b k_nom) Δξ``. Implements eq. (63)."""
    return np.asarray(e_desired_xy, float) + (1.0 + b_s * k_nom_per_s) * np.asarray(
        delta_dcm_xy, float
    )


def hip_height_offset(
    delta_dcm_xy: ArrayLike,
    delta_e_ankle_xy: ArrayLike,
    b_s: float,
    k_hhv_per_s: float,
    small_error_m: float = 1e-9,
) -> FloatArray:
    """``Δe_hhv = (1 + b k_hhv − Δξ·Δe_ankle / Δξ·Δξ) Δξ``. Implements eqs. (70)–(72).

    It is the offset along Δξ that makes V̇ of e_ankle + Δe_hhv equal V̇_hhv
    (eq. 71 solved for λ); it vanishes when V̇_ankle = V̇_hhv. Zero when
    ``|Δξ| ≤ small_error_m``.
    """
    d = np.asarray(delta_dcm_xy, float)
    dd = float(d @ d)
    if math.sqrt(dd) <= small_error_m:
        return np.zeros(2)
    lam = 1.0 + b_s * k_hhv_per_s - float(d @ np.asarray(delta_e_ankle_xy, float)) / dd
    return lam * d


def support_polygon(contacts: tuple[Contact, ...]) -> FloatArray:
    """Convex hull (K, 2) of the horizontal projections of the contacts' CoP areas."""
    pts = [c.cop_corners_world[:, :2] for c in contacts if isinstance(c, SurfaceContact)]
    pts += [c.position[None, :2] for c in contacts if not isinstance(c, SurfaceContact)]
    if not pts:
        return poly.empty()
    return poly.convex_hull(np.vstack(pts))


def clip_into_polygon(point_xy: ArrayLike, polygon: ArrayLike, origin_xy: ArrayLike) -> FloatArray:
    """``point`` if inside ``polygon``; else the boundary point on the segment from
    ``origin`` (when origin is inside), else the nearest boundary point."""
    p = np.asarray(point_xy, float)
    pg = np.asarray(polygon, float).reshape(-1, 2)
    o = np.asarray(origin_xy, float)
    if len(pg) == 0:
        return o.copy()
    if len(pg) < 3:
        return pg.mean(axis=0)
    if poly.contains(pg, p):
        return p.copy()
    if poly.contains(pg, o):  # bisection on the segment o → p
        lo, hi = 0.0, 1.0
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            if poly.contains(pg, o + mid * (p - o)):
                lo = mid
            else:
                hi = mid
        return o + lo * (p - o)
    best, best_d = pg[0], math.inf
    for i in range(len(pg)):
        a, b = pg[i], pg[(i + 1) % len(pg)]
        ab = b - a
        t = float(np.clip((p - a) @ ab / max(float(ab @ ab), 1e-300), 0.0, 1.0))
        q = a + t * ab
        dq = float(np.linalg.norm(p - q))
        if dq < best_d:
            best, best_d = q, dq
    return np.asarray(best, float)


def commanded_ecmp_xy(
    e_desired_xy: ArrayLike,
    delta_dcm_xy: ArrayLike,
    e_ankle_xy: ArrayLike,
    b_s: float,
    gains: RecoveryGains,
    e_nom_xy: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray, Phase, dict[str, float]]:
    """The case distinction of eq. (74) given e_ankle. Implements eqs. (69), (73), (74).

    ``e_nom_xy``: eq. (63) of these arguments when the caller has it (else computed).

    Returns:
        (e_cmd_xy, Δe_hhv applied, phase, {"nom", "ankle", "hhv", "cmd"} V̇).
    """
    e_d = np.asarray(e_desired_xy, float)
    d = np.asarray(delta_dcm_xy, float)
    e_ankle = np.asarray(e_ankle_xy, float)
    e_nom = nominal_ecmp_xy(e_d, d, b_s, gains.k_nom_per_s) if e_nom_xy is None else e_nom_xy
    de_ankle = e_ankle - e_d
    v_nom = lyapunov_rate_of_gain(d, gains.k_nom_per_s)
    v_ankle = lyapunov_rate(d, de_ankle, b_s)
    v_hhv = lyapunov_rate_of_gain(d, gains.k_hhv_per_s)
    zero = np.zeros(2)
    gap = e_ankle - e_nom
    # |·| as sqrt(x·x): the arithmetic of np.linalg.norm, without its overhead
    if math.sqrt(float(gap.dot(gap))) <= gains.nominal_tol_m:
        e_cmd, de_hhv, phase = e_nom, zero, "nominal"
    elif (
        v_ankle <= v_hhv
        or not gains.hhv_enabled
        or math.sqrt(float(d.dot(d))) <= gains.small_error_m
    ):
        e_cmd, de_hhv, phase = e_ankle, zero, "ankle_saturated"
    else:
        de_hhv = hip_height_offset(d, de_ankle, b_s, gains.k_hhv_per_s, gains.small_error_m)
        e_cmd, phase = e_ankle + de_hhv, "hip_height"
    v_cmd = lyapunov_rate(d, e_cmd - e_d, b_s)
    rates = {"nom": v_nom, "ankle": v_ankle, "hhv": v_hhv, "cmd": v_cmd}
    return np.asarray(e_cmd, float), de_hhv, phase, rates  # type: ignore[return-value]


def _vec3(name: str, v: ArrayLike) -> FloatArray:
    a = v if type(v) is np.ndarray and v.dtype == np.float64 else np.asarray(v, float)
    if a.ndim != 1:
        a = a.reshape(-1)
    # a finite sum means finite entries (NaN/inf propagate); only a sum that overflows
    # needs the element-wise test
    if a.shape[0] != 3 or not (math.isfinite(sum(a.tolist())) or bool(np.all(np.isfinite(a)))):
        raise RecoveryError(name, f"must be 3 finite numbers, got {np.asarray(v)!r}")
    return a


class RecoveryLaw:
    """Algorithm 1 of the paper for one contact configuration.

    Holds one :class:`~ecmp_viz.control.ankle_qp.AnkleQp` (matrices built
    once, warm-started); build a new law (or call :meth:`with_contacts`)
    when the contact set changes.

    Args:
        ankle_qp: the ankle QP of the active contacts.
        gains: gains and switches.
    """

    def __init__(self, ankle_qp: AnkleQp, gains: RecoveryGains | None = None) -> None:
        self.ankle_qp = ankle_qp
        self.gains = gains or RecoveryGains()
        self._support = support_polygon(ankle_qp.contacts)

    @classmethod
    def for_contacts(
        cls,
        contacts: tuple[Contact, ...],
        gains: RecoveryGains | None = None,
        kinds: tuple[str, ...] | None = None,
    ) -> RecoveryLaw:
        """Build the ankle QP of ``contacts`` and the law."""
        return cls(AnkleQp(contacts, kinds), gains)

    def with_contacts(self, contacts: tuple[Contact, ...]) -> RecoveryLaw:
        """A law with the same gains, weights and kinds for another contact set."""
        qp = AnkleQp(contacts, self.ankle_qp.kinds, self.ankle_qp.weights)
        return RecoveryLaw(qp, self.gains)

    def step(
        self,
        com_m: ArrayLike,
        b_s: float,
        mass_kg: float,
        dcm_m: ArrayLike,
        dcm_desired_m: ArrayLike,
        ecmp_desired_m: ArrayLike,
        tau_c_cmd_nm: ArrayLike,
        e_z_cmd_m: float | None = None,
        fallback_polygon: ArrayLike | None = None,
    ) -> RecoveryCommand:
        """One control tick.

        Args:
            com_m: CoM x (3,) [m].
            b_s: DCM time constant [s].
            mass_kg: total mass [kg].
            dcm_m: measured DCM ξ (3,) [m].
            dcm_desired_m: reference DCM ξ^d (3,) [m].
            ecmp_desired_m: reference eCMP e^d (3,) [m].
            tau_c_cmd_nm: commanded torque about the CoM τ_c_cmd (3,) [N·m].
            e_z_cmd_m: commanded vertical eCMP, which is also e_z_nom; None =
                eq. (22)'s z row, ``e^d_z + (1 + b k_nom) Δξ_z``.
            fallback_polygon: (K, 2) polygon used if the ankle QP fails
                (default: the contacts' support polygon).

        Returns:
            The :class:`RecoveryCommand`.
        """
        g = self.gains
        if not (math.isfinite(float(b_s)) and float(b_s) > 0.0):
            raise RecoveryError("b_s", f"must be finite and > 0, got {b_s!r}")
        b_s = float(b_s)
        com = _vec3("com_m", com_m)
        xi = _vec3("dcm_m", dcm_m)
        xi_d = _vec3("dcm_desired_m", dcm_desired_m)
        e_d = _vec3("ecmp_desired_m", ecmp_desired_m)
        tau = _vec3("tau_c_cmd_nm", tau_c_cmd_nm)
        dxi = xi - xi_d
        if e_z_cmd_m is None:  # eq. (22), z row
            e_z_cmd = float(dcm_tracking_ecmp(e_d[2], xi[2], xi_d[2], g.k_nom_per_s, b_s))
        else:
            e_z_cmd = float(e_z_cmd_m)
        e_z_nom = e_z_cmd  # e_z_cmd = e_z_nom (sec. 5.1)
        e_nom_xy = nominal_ecmp_xy(e_d[:2], dxi[:2], b_s, g.k_nom_per_s)
        direction = orthogonal_direction(dxi[:2], g.small_error_m)
        res = self.ankle_qp.solve(com, b_s, mass_kg, e_nom_xy, e_d[:2], direction, e_z_cmd, tau)
        fallback = not res.ok
        if fallback:
            pg = self._support if fallback_polygon is None else np.asarray(fallback_polygon, float)
            e_ankle = clip_into_polygon(e_nom_xy, pg, e_d[:2])
        else:
            e_ankle = res.e_ankle_xy
        e_cmd_xy, de_hhv, phase, rates = commanded_ecmp_xy(
            e_d[:2], dxi[:2], e_ankle, b_s, g, e_nom_xy
        )
        e_cmd = np.array([e_cmd_xy[0], e_cmd_xy[1], e_z_cmd])
        return RecoveryCommand(
            e_nom=np.array([e_nom_xy[0], e_nom_xy[1], e_z_nom]),
            e_ankle_xy=np.asarray(e_ankle, float),
            delta_e_hhv_xy=de_hhv,
            e_cmd=e_cmd,
            force_cmd_n=force_from_ecmp(com, e_cmd, mass_kg, b_s),
            vdot_nom=rates["nom"],
            vdot_ankle=rates["ankle"],
            vdot_hhv=rates["hhv"],
            vdot_cmd=rates["cmd"],
            phase=phase,
            fallback=fallback,
            ankle=res,
        )


# -- contract 1: ``ecmp-viz recover`` ------------------------------------------------
def recover_scenario(scenario: Scenario, source: str = "<dict>") -> dict[str, object]:
    """Run one tick of the law on a parsed scenario; contract 1's JSON object.

    ``e_z`` and ``tau_c`` of the frame are the commanded vertical eCMP and
    torque; ``dcm``, ``dcm_desired``, ``k_nom`` and ``k_hhv`` are required;
    ``ecmp_desired`` defaults to ξ^d − (0, 0, Δz).

    Raises:
        ScenarioError: a required field is missing or a gain is invalid.
    """
    frame = scenario.frame
    for name, value in (
        ("dcm", frame.dcm),
        ("dcm_desired", frame.dcm_desired),
        ("k_nom", scenario.k_nom),
        ("k_hhv", scenario.k_hhv),
    ):
        if value is None:
            raise ScenarioError(source, name, "is required by recover")
    if not frame.contacts:
        raise ScenarioError(source, "contacts", "recover needs at least one contact")
    assert scenario.k_nom is not None and scenario.k_hhv is not None  # checked above
    assert frame.dcm is not None and frame.dcm_desired is not None
    e_d = frame.ecmp_desired_or_default
    assert e_d is not None  # dcm_desired is given
    try:
        gains = RecoveryGains(k_nom_per_s=scenario.k_nom, k_hhv_per_s=scenario.k_hhv)
    except RecoveryError as exc:
        raise ScenarioError(source, exc.field.replace("_per_s", ""), str(exc)) from None
    law = RecoveryLaw.for_contacts(frame.contacts, gains, scenario.constraints)
    cmd = law.step(
        frame.com,
        frame.b,
        frame.mass,
        frame.dcm,
        frame.dcm_desired,
        e_d,
        frame.tau_c,
        e_z_cmd_m=frame.e_z,
    )
    return cmd.to_json()


def recover_from_dict(d: dict[str, object], source: str = "<dict>") -> dict[str, object]:
    """Contract 1's ``recover`` on a contract-2 scenario dict (see :func:`recover_scenario`)."""
    return recover_scenario(scenario_from_dict(d, source), source)
