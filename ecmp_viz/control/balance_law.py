"""The paper's push-recovery law (eqs. 63–74) as the simulation's balance law.

Per tick (Algorithm 1 of the paper):

1. τ_c_cmd from the base-orientation PD of eqs. (95)–(97), simplified: no
   feed-forward term (the reference is a rest posture), the rotational spring
   and damper of the base plus a damping of the centroidal angular momentum
   (:func:`ecmp_viz.wbc.balance.base_torque_command`);
2. e_z_cmd from the z row of the DCM law (22) (``RecoveryLaw.step`` with
   ``e_z_cmd_m=None``);
3. e_ankle from the ankle QP (64)–(65) on the measured contacts, e_cmd from
   the case distinction (74), the four V̇ of eqs. (49), (67), (68);
4. f_cmd = m/b² (x − e_cmd) (eq. 94), handed to the whole-body QP.

The ankle QP's matrices depend on the contact poses; it is rebuilt (≈ 1 ms)
only when a contact moved by more than ``rebuild_m`` / ``rebuild_rad`` since
the last build (a rolling foot, the roller board), never every tick.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ecmp_viz.control.ankle_qp import orthogonal_direction
from ecmp_viz.control.recovery import RecoveryGains, RecoveryLaw
from ecmp_viz.control.state import BalanceOutput, Estimate, Reference
from ecmp_viz.geometry.contacts import Contact
from ecmp_viz.wbc.balance import base_torque_command

#: Phase names as integers, for the per-tick record.
PHASES = ("nominal", "ankle_saturated", "hip_height")


@dataclass(frozen=True)
class RecoveryBalanceGains:
    """Gains of the recovery balance law.

    Attributes:
        k_nom_per_s: k_ξ,nom of eq. (63) (paper: 4 1/s).
        k_hhv_per_s: k_ξ,hhv of eq. (68) (paper, balancing: 1 1/s).
        k_rot, d_rot, k_l: base-orientation spring [N·m/rad], damper [N·m·s/rad]
            and angular-momentum damping [1/s] of eq. (97) (simplified).
        rebuild_m, rebuild_rad: contact displacement / rotation that triggers a
            rebuild of the ankle QP [m], [rad].
    """

    k_nom_per_s: float = 4.0
    k_hhv_per_s: float = 1.0
    k_rot: float = 150.0
    d_rot: float = 30.0
    k_l: float = 2.0
    rebuild_m: float = 2e-3
    rebuild_rad: float = 0.02


def _moved(pos: list, nrm: list, built: tuple, g: RecoveryBalanceGains) -> bool:
    """A contact moved by more than ``rebuild_m`` (any coordinate) or its normal turned by
    more than ``rebuild_rad`` (chord length) since the ankle QP was built (scalar math:
    this runs every tick)."""
    for p, p0 in zip(pos, built[1], strict=True):
        if max(abs(p[0] - p0[0]), abs(p[1] - p0[1]), abs(p[2] - p0[2])) > g.rebuild_m:
            return True
    for n, n0 in zip(nrm, built[2], strict=True):
        dx, dy, dz = n[0] - n0[0], n[1] - n0[1], n[2] - n0[2]
        if math.sqrt(dx * dx + dy * dy + dz * dz) > g.rebuild_rad:
            return True
    return False


class RecoveryBalance:
    """A :class:`ecmp_viz.control.law.BalanceLaw` running :class:`RecoveryLaw`.

    Args:
        gains: gains of the law.
        hhv_enabled: the hip/height-variation branch of eq. (74) (False: e_cmd
            stays at e_ankle, the paper's "ankle strategy" variant).

    Attributes:
        rebuilds: how many times the ankle QP was (re)built.
        fallbacks: ticks where the ankle QP failed and the safe command was used.
        reports_boundary: True: given a ``boundary_direction_xy`` (the step strategy,
            sec. 5.2.1), a tick also solves the ankle QP towards a far point
            e^d + 1 m · a along this direction a, which gives the boundary point of
            the feasible ankle set on that ray: Δe_ankle of eqs. (66), (77) is that
            boundary point minus e^d ("the boundary point on the feasible eCMP
            set"), whatever e_nom is. Reported as ``e_ankle_boundary_xy``.
    """

    reports_boundary = True

    def __init__(self, gains: RecoveryBalanceGains | None = None, hhv_enabled: bool = True):
        self.gains = gains or RecoveryBalanceGains()
        g = self.gains
        self.law_gains = RecoveryGains(
            k_nom_per_s=g.k_nom_per_s, k_hhv_per_s=g.k_hhv_per_s, hhv_enabled=hhv_enabled
        )
        self._law: RecoveryLaw | None = None
        self._built: tuple[tuple[str, ...], list, list] | None = None
        self.rebuilds = 0
        self.fallbacks = 0

    def _law_for(self, contacts: tuple[Contact, ...]) -> RecoveryLaw:
        names = tuple(c.name for c in contacts)
        pos = [c.position.tolist() for c in contacts]
        nrm = [c.R_world_contact[:, 2].tolist() for c in contacts]
        b = self._built
        if self._law is None or b is None or b[0] != names or _moved(pos, nrm, b, self.gains):
            if self._law is None:
                self._law = RecoveryLaw.for_contacts(contacts, self.law_gains)
            else:
                self._law = self._law.with_contacts(contacts)
            self._built = (names, pos, nrm)
            self.rebuilds += 1
        return self._law

    def __call__(
        self,
        est: Estimate,
        ref: Reference,
        contacts: Sequence[Contact],
        boundary_direction_xy: np.ndarray | None = None,
    ) -> BalanceOutput:
        """One tick: τ_c_cmd (95–97), law (63–74), f_cmd (94)."""
        g = self.gains
        c = est.centroidal
        law = self._law_for(tuple(contacts))
        tau_c = base_torque_command(
            est.R_base, est.omega_world, ref.R_base_ref, c.l_c, g.k_rot, g.d_rot, g.k_l
        )
        cmd = law.step(c.com, ref.b, ref.mass, c.dcm, ref.dcm_desired, ref.ecmp_desired, tau_c)
        if cmd.fallback:
            self.fallbacks += 1
        f = cmd.force_cmd_n  # = com_force_command(x, e_cmd, m, b), eq. (94), computed by the law
        boundary = None
        a = boundary_direction_xy
        if a is not None and float(np.linalg.norm(a)) > 1e-9:
            a = np.asarray(a, float) / float(np.linalg.norm(a))
            e_d = np.asarray(ref.ecmp_desired, float)[:2]
            res = law.ankle_qp.solve(
                c.com,
                ref.b,
                ref.mass,
                e_d + a,
                e_d,
                orthogonal_direction(a),
                float(cmd.e_cmd[2]),
                tau_c,
            )
            boundary = res.e_ankle_xy if res.ok else cmd.e_ankle_xy
        vdot = (cmd.vdot_nom, cmd.vdot_ankle, cmd.vdot_hhv, cmd.vdot_cmd)
        return BalanceOutput(
            cmd.e_cmd, f, tau_c, cmd.e_nom, cmd.e_ankle_xy, vdot, cmd.phase, cmd.fallback, boundary
        )
