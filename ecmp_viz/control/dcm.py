"""3D-DCM point relations (paper section 2.3, eqs. 10–18 and 20–22; V̇ of eqs. 49–51).

Pure functions on numpy arrays. Points are world-frame positions [m], CoM
velocities [m/s], accelerations [m/s²]; ``b`` is the DCM time constant [s]
and ``delta_z_m`` the VRP height above the eCMP [m], ``b = sqrt(Δz / g)``.
Every function broadcasts over leading axes (the last axis has length 3), except the
scalar V̇ of :func:`lyapunov_rate` and :func:`lyapunov_rate_of_gain` (one error vector).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ecmp_viz.errors import EcmpVizError
from ecmp_viz.spatial import GRAVITY_MPS2, gravity_vector

_G_VEC = gravity_vector()
_E_Z = np.array([0.0, 0.0, 1.0])

FloatArray = NDArray[np.float64]


class DcmParameterError(EcmpVizError, ValueError):
    """A DCM parameter (Δz, b, mass, gain) is out of its valid range.

    Attributes:
        field: name of the offending parameter.
    """

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        super().__init__(f"{field!r}: {message}")


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0.0:
        raise DcmParameterError(name, f"must be finite and > 0, got {value!r}")
    return value


def time_constant_s(delta_z_m: float) -> float:
    """DCM time constant ``b = sqrt(Δz / g)`` [s] (below eq. 12).

    Raises:
        DcmParameterError: ``delta_z_m`` is not finite and positive.
    """
    return math.sqrt(_positive("delta_z_m", delta_z_m) / GRAVITY_MPS2)


def delta_z_m(b_s: float) -> float:
    """VRP height ``Δz = g b²`` [m], the inverse of :func:`time_constant_s`."""
    b_s = _positive("b_s", b_s)
    return GRAVITY_MPS2 * b_s * b_s


def dcm(com_m: ArrayLike, com_vel_mps: ArrayLike, b_s: float) -> FloatArray:
    """DCM ``ξ = x + b ẋ``. Implements eq. (12)."""
    b_s = _positive("b_s", b_s)
    return np.asarray(com_m, float) + b_s * np.asarray(com_vel_mps, float)


def vrp(com_m: ArrayLike, com_acc_mps2: ArrayLike, b_s: float) -> FloatArray:
    """VRP ``v = x − b² ẍ``. Implements eq. (14)."""
    b_s = _positive("b_s", b_s)
    return np.asarray(com_m, float) - b_s * b_s * np.asarray(com_acc_mps2, float)


def dcm_velocity(dcm_m: ArrayLike, vrp_m: ArrayLike, b_s: float) -> FloatArray:
    """DCM dynamics ``ξ̇ = (ξ − v) / b``. Implements eq. (13)."""
    b_s = _positive("b_s", b_s)
    return (np.asarray(dcm_m, float) - np.asarray(vrp_m, float)) / b_s


def com_velocity(com_m: ArrayLike, dcm_m: ArrayLike, b_s: float) -> FloatArray:
    """Stable CoM dynamics ``ẋ = −(x − ξ) / b``. Implements eq. (15)."""
    b_s = _positive("b_s", b_s)
    return -(np.asarray(com_m, float) - np.asarray(dcm_m, float)) / b_s


def ecmp_from_force(com_m: ArrayLike, force_n: ArrayLike, mass_kg: float, b_s: float) -> FloatArray:
    """eCMP ``e = x − (b²/m) f`` from the total contact force f [N]. Implements eq. (17)."""
    b_s = _positive("b_s", b_s)
    mass_kg = _positive("mass_kg", mass_kg)
    return np.asarray(com_m, float) - (b_s * b_s / mass_kg) * np.asarray(force_n, float)


def force_from_ecmp(com_m: ArrayLike, ecmp_m: ArrayLike, mass_kg: float, b_s: float) -> FloatArray:
    """Total contact force ``f = (m / b²)(x − e)`` [N]. Implements eq. (16)."""
    b_s = _positive("b_s", b_s)
    mass_kg = _positive("mass_kg", mass_kg)
    return (mass_kg / (b_s * b_s)) * (np.asarray(com_m, float) - np.asarray(ecmp_m, float))


def ecmp_from_acceleration(com_m: ArrayLike, com_acc_mps2: ArrayLike, b_s: float) -> FloatArray:
    """eCMP ``e = x − b² (ẍ − g)``: eq. (17) through :func:`ecmp_from_force`.

    Newton (eq. 10) gives f/m = ẍ − g; passed as the force of a unit mass, the
    arithmetic is exactly ``x − b² (ẍ − g)``.
    """
    return ecmp_from_force(com_m, np.asarray(com_acc_mps2, float) - _G_VEC, 1.0, b_s)


def force_from_acceleration(com_acc_mps2: ArrayLike, mass_kg: float) -> FloatArray:
    """Total contact force ``f = m (ẍ − g)`` [N] of a CoM acceleration. Implements eq. (10).

    Shape (..., 3); eq. (10) solved for f.
    """
    mass_kg = _positive("mass_kg", mass_kg)
    return mass_kg * (np.asarray(com_acc_mps2, float) - _G_VEC)


def vrp_from_ecmp(ecmp_m: ArrayLike, delta_z: float) -> FloatArray:
    """VRP ``v = e + (0, 0, Δz)``. Implements eq. (18)."""
    delta_z = _positive("delta_z_m", delta_z)
    return np.asarray(ecmp_m, float) + delta_z * _E_Z


def ecmp_from_vrp(vrp_m: ArrayLike, delta_z: float) -> FloatArray:
    """eCMP ``e = v − (0, 0, Δz)``, the inverse of eq. (18)."""
    delta_z = _positive("delta_z_m", delta_z)
    return np.asarray(vrp_m, float) - delta_z * _E_Z


def dcm_tracking_ecmp(
    ecmp_desired_m: ArrayLike,
    dcm_m: ArrayLike,
    dcm_desired_m: ArrayLike,
    gain_per_s: ArrayLike,
    b_s: float,
) -> FloatArray:
    """DCM tracking law ``e_cmd = e^d + (I + b K_ξ) Δξ`` with ``Δξ = ξ − ξ^d``.

    Implements eq. (22) (eq. (21) shifted by eq. (18)); the closed loop is
    ``Δξ̇ = −K_ξ Δξ`` (eq. 20).

    Args:
        ecmp_desired_m: e^d, shape (..., 3) or (..., 2).
        dcm_m: measured DCM ξ, same shape.
        dcm_desired_m: reference DCM ξ^d, same shape.
        gain_per_s: K_ξ as a scalar or a per-axis diagonal [1/s].
        b_s: DCM time constant [s].
    """
    b_s = _positive("b_s", b_s)
    k = np.asarray(gain_per_s, float)
    delta = np.asarray(dcm_m, float) - np.asarray(dcm_desired_m, float)
    return np.asarray(ecmp_desired_m, float) + (1.0 + b_s * k) * delta


def lyapunov_rate(delta_dcm_m: ArrayLike, delta_ecmp_m: ArrayLike, b_s: float) -> float:
    """``V̇ = (1/b)(Δξ·Δξ − Δξ·Δe)`` for ``V = ½ Δξ·Δξ`` [m²/s]. Implements eqs. (49), (67).

    SUPPLEMENT: ``Δξ̇ = (Δξ − Δe)/b``. With Δe = Δe_ankle it is V̇_ankle (eq. 67); with
    eq. (22) and ``K_ξ = k I`` it equals ``−k Δξ·Δξ`` (eq. 51, :func:`lyapunov_rate_of_gain`).
    ``delta_dcm_m`` Δξ and ``delta_ecmp_m`` Δe = e − e^d: vectors of one length (2 or 3).
    """
    b_s = _positive("b_s", b_s)
    d = np.asarray(delta_dcm_m, float)
    de = np.asarray(delta_ecmp_m, float)
    return float(d @ d - d @ de) / b_s


def lyapunov_rate_of_gain(delta_dcm_m: ArrayLike, k_per_s: float) -> float:
    """``V̇ = −k Δξ·Δξ`` [m²/s] of the DCM law with ``K_ξ = k I``. Implements eqs. (51), (68).

    With k = k_hhv it is V̇_hhv (eq. 68); with k = k_nom, V̇_nom (sec. 5.1).
    """
    d = np.asarray(delta_dcm_m, float)
    return -float(k_per_s) * float(d @ d)
