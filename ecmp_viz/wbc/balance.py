"""A simple DCM balance law feeding the whole-body QP (stand-in for the recovery law).

e_cmd = e^d + (1 + b k) Δξ (eq. 22), f_cmd = m/b² (x − e_cmd) (eqs. 16, 94) and a
torque about the CoM from base-orientation and angular-momentum feedback (the
impedance part of eq. 97, plus damping of the centroidal angular momentum).
The paper's push-recovery law (eqs. 63-74, ``ecmp_viz.control``) replaces
:meth:`DcmBalance.command` by producing its own e_cmd; it then calls
:func:`com_force_command` the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ecmp_viz.control.dcm import dcm_tracking_ecmp, force_from_ecmp
from ecmp_viz.control.state import BalanceOutput

__all__ = ["BalanceOutput", "DcmBalance", "base_torque_command", "com_force_command"]


def com_force_command(com: np.ndarray, e_cmd: np.ndarray, mass: float, b: float) -> np.ndarray:
    """f_cmd = (m / b²)(x − e_cmd) [N]. Implements eq. (94)."""
    return force_from_ecmp(com, e_cmd, mass, b)


def base_torque_command(
    R_world_base: np.ndarray,
    omega_base_world: np.ndarray,
    R_world_base_ref: np.ndarray,
    l_c: np.ndarray,
    k_rot: float = 150.0,
    d_rot: float = 30.0,
    k_l: float = 2.0,
) -> np.ndarray:
    """τ_c_cmd = −K log(R R_refᵀ) − D ω − k_l l_c [N·m], world axes. Implements eq. (97).

    The first two terms are the rotational spring and damper of eq. (97); the
    last one damps the centroidal angular momentum l_c [kg·m²/s].
    """
    err = pin.log3(R_world_base @ R_world_base_ref.T)
    return -k_rot * err - d_rot * np.asarray(omega_base_world) - k_l * np.asarray(l_c)


@dataclass(frozen=True)
class DcmBalance:
    """Stand-in balance law: DCM tracking with a constant gain (eq. 22).

    Attributes:
        k_dcm: K_ξ = k I [1/s] (paper k_nom = 4).
        k_rot, d_rot, k_l: gains of :func:`base_torque_command`.
        clip_to: optional horizontal box (x_min, x_max, y_min, y_max) [m] for
            e_cmd (a crude "ankle only" clip; the recovery law does it properly).
    """

    k_dcm: float = 4.0
    k_rot: float = 150.0
    d_rot: float = 30.0
    k_l: float = 2.0
    clip_to: tuple[float, float, float, float] | None = None

    def command(
        self,
        com: np.ndarray,
        dcm: np.ndarray,
        dcm_desired: np.ndarray,
        ecmp_desired: np.ndarray,
        b: float,
        mass: float,
        R_world_base: np.ndarray,
        omega_base_world: np.ndarray,
        R_world_base_ref: np.ndarray,
        l_c: np.ndarray,
    ) -> BalanceOutput:
        """One tick of eq. (22) + eq. (94) + eq. (97)."""
        e = dcm_tracking_ecmp(ecmp_desired, dcm, dcm_desired, self.k_dcm, b)
        e_nom = e.copy()
        if self.clip_to is not None:
            x0, x1, y0, y1 = self.clip_to
            e[0] = min(max(e[0], x0), x1)
            e[1] = min(max(e[1], y0), y1)
        f = com_force_command(com, e, mass, b)
        tau = base_torque_command(
            R_world_base,
            omega_base_world,
            R_world_base_ref,
            l_c,
            self.k_rot,
            self.d_rot,
            self.k_l,
        )
        return BalanceOutput(e, f, tau, e_nom, e[:2])
