"""The paper's push-recovery law (eqs. 63–74) as the simulation's balance law.

Per tick (Algorithm 1 of the paper):

1. τ_c from eq. (95): τ_ff + τ_imp. τ_ff (eq. 96) is the feed-forward of the
   whole-body reference motion; the reference here is a rest posture
   (ẍ^d = ẋ^d = 0), so τ_ff = 0 exactly. τ_imp is eq. (97), the rotational spring
   and damper of the base (:func:`ecmp_viz.wbc.balance.base_torque_command`; the
   optional ``k_l`` damping of the centroidal angular momentum is not in eq. 97 and
   is off by default);
2. e_z_cmd from the z row of the DCM law (22) (``RecoveryLaw.step`` with
   ``e_z_cmd_m=None``);
3. e_ankle from the ankle QP (64)–(65) on the measured contacts, e_cmd from the
   case distinction (74), the four V̇ of eqs. (49), (67), (68). The ankle QP sees
   τ_c without the part of τ_imp whose CoP-set shift opposes the DCM error
   (:func:`assisting_torque`): the paper schedules the push recovery independently
   of the posture recovery (sec. 6.2, between ③ and ④), and a posture torque that
   shrinks the ankle set towards Δξ would otherwise hold the law in the hip phase;
4. the realisable CoM wrench: when e_cmd is outside the ankle set (hip/height
   phase) or τ_imp was cut in 3., a QP with the whole-body controller's CoM-task
   weights (:meth:`RecoveryBalance._realisable`) finds the (τ_c, e_z) the contacts
   produce together with e_cmd,xy, closest to (τ_imp, e_z_cmd). The law commands
   those: τ_c_cmd is the hip strategy's torque and e_cmd[2] the height variation's
   vertical eCMP, so the whole-body QP realises the command instead of trading it
   off (issue #15.2: before, τ_c_cmd reached 145 N·m against ≤ 36 N·m realised);
5. f_cmd = m/b² (x − e_cmd) (eq. 94), handed to the whole-body QP.

The ankle QP's matrices depend on the contact poses; it (and the realisation QP)
is rebuilt (≈ 1 ms) only when a contact moved by more than ``rebuild_m`` /
``rebuild_rad`` since the last build (a rolling foot, the roller board), never
every tick.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ecmp_viz.control.ankle_qp import AnkleQp, AnkleQpWeights, orthogonal_direction
from ecmp_viz.control.recovery import RecoveryError, RecoveryGains, RecoveryLaw
from ecmp_viz.control.state import BalanceOutput, Estimate, Reference
from ecmp_viz.geometry.contacts import Contact
from ecmp_viz.spatial import norm
from ecmp_viz.wbc.balance import base_torque_command, com_force_command
from ecmp_viz.wbc.strategies import Strategies
from ecmp_viz.wbc.tasks import WbcGains

#: Values of ``RecoveryBalanceGains.ankle_torque``.
ANKLE_TORQUES = ("assisting", "impedance", "feedforward")

#: Weight multiplier of a switched-off strategy's residual in the realisation QP.
STRICT = 1e6

#: Phase names as integers, for the per-tick record.
PHASES = ("nominal", "ankle_saturated", "hip_height")


@dataclass(frozen=True)
class RecoveryBalanceGains:
    """Gains of the recovery balance law.

    Attributes:
        k_nom_per_s: k_ξ,nom of eq. (63) (paper: 4 1/s).
        k_hhv_per_s: k_ξ,hhv of eq. (68) (paper, balancing: 1 1/s).
        k_rot, d_rot: base-orientation spring [N·m/rad] and damper [N·m·s/rad] of
            eq. (97).
        k_l: damping of the centroidal angular momentum [1/s] (not in eq. 97; 0).
        rebuild_m, rebuild_rad: contact displacement / rotation that triggers a
            rebuild of the ankle QP [m], [rad].
        ankle_torque: the τ_c the ankle QP (64) sees: "assisting" (τ_ff + τ_imp
            without the shift that opposes Δξ, :func:`assisting_torque`),
            "impedance" (τ_ff + τ_imp) or "feedforward" (τ_ff only).
        realise: command the realisable (τ_c, e_z) (step 4 of the module doc).
        realise_height: ... including e_z (False: only τ_c, e_z stays eq. 22's).
        realise_regularization: Q_r of the realisation QP (relative to w_force_xy).
    """

    k_nom_per_s: float = 4.0
    k_hhv_per_s: float = 1.0
    k_rot: float = 150.0
    d_rot: float = 30.0
    k_l: float = 0.0
    rebuild_m: float = 2e-3
    rebuild_rad: float = 0.02
    ankle_torque: str = "assisting"
    realise: bool = True
    realise_height: bool = True
    realise_regularization: float = 1e-6

    def __post_init__(self) -> None:
        if self.ankle_torque not in ANKLE_TORQUES:
            raise RecoveryError("ankle_torque", f"{self.ankle_torque!r} not in {ANKLE_TORQUES}")
        if not (math.isfinite(self.realise_regularization) and self.realise_regularization > 0):
            raise RecoveryError("realise_regularization", "must be finite and > 0")


def contacts_moved(pos: list, nrm: list, built: tuple, g: RecoveryBalanceGains) -> bool:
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


def assisting_torque(tau_nm: np.ndarray, delta_dcm_m: np.ndarray) -> np.ndarray:
    """τ without the part that shifts the CoP set of the feet against the DCM error.

    A torque about the CoM shifts the horizontal eCMP set of a horizontal contact by
    (b²/m)(τ_y, −τ_x)/h_x (eq. 28/30 with n = ẑ): a posture-restoring torque whose
    shift points away from Δξ makes the ankle set look smaller in the recovery
    direction. The paper schedules the push recovery independently of the posture
    recovery (sec. 6.2: between ③ and ④ the eCMP task leaves no nullspace for the
    posture), so the ankle QP sees τ with that component of the shift removed;
    the shift orthogonal to Δξ and a shift towards Δξ are kept.
    """
    tau = np.asarray(tau_nm, float).copy()
    d = np.asarray(delta_dcm_m, float)[:2]
    n = float(np.hypot(d[0], d[1]))
    if n <= 1e-9:
        return tau
    a = d / n
    shift = np.array([tau[1], -tau[0]])  # ∝ the set shift (positive factor b²/(m h_x))
    along = float(shift @ a)
    if along < 0.0:
        shift = shift - along * a
        tau[0], tau[1] = -shift[1], shift[0]
    return tau


class RecoveryBalance:
    """A :class:`ecmp_viz.control.law.BalanceLaw` running :class:`RecoveryLaw`.

    Args:
        gains: gains of the law.
        hhv_enabled: the hip/height-variation branch of eq. (74) (False: e_cmd
            stays at e_ankle, the paper's "ankle strategy" variant).
        strategies: the whole-body QP's strategy switches (which of τ_c / e_z the
            realisation QP may move; None: hip and height on). A live change of the
            switches builds a new law (``Controller.set_config``).
        wbc_gains: the whole-body QP's gains (its CoM-task weights set the realisation
            QP's; None: the defaults).

    Attributes:
        rebuilds: how many times the ankle QP was (re)built.
        fallbacks: ticks where the ankle QP failed and the safe command was used.
        realisations: ticks whose (τ_c, e_z) came from the realisation QP.
        reports_boundary: True: given a ``boundary_direction_xy`` (the step strategy,
            sec. 5.2.1), a tick also solves the ankle QP towards a far point
            e^d + 1 m · a along this direction a, which gives the boundary point of
            the feasible ankle set on that ray: Δe_ankle of eqs. (66), (77) is that
            boundary point minus e^d ("the boundary point on the feasible eCMP
            set"), whatever e_nom is. Reported as ``e_ankle_boundary_xy``.
    """

    reports_boundary = True

    def __init__(
        self,
        gains: RecoveryBalanceGains | None = None,
        hhv_enabled: bool = True,
        strategies: Strategies | None = None,
        wbc_gains: WbcGains | None = None,
    ):
        self.gains = gains or RecoveryBalanceGains()
        g = self.gains
        self.law_gains = RecoveryGains(
            k_nom_per_s=g.k_nom_per_s, k_hhv_per_s=g.k_hhv_per_s, hhv_enabled=hhv_enabled
        )
        self.strategies = strategies or Strategies()
        self.wbc_gains = wbc_gains or WbcGains()
        self._law: RecoveryLaw | None = None
        self._built: tuple[tuple[str, ...], list, list] | None = None
        self._realiser: tuple[RecoveryLaw, tuple[bool, bool], AnkleQp] | None = None
        self.rebuilds = 0
        self.fallbacks = 0
        self.realisations = 0

    def _law_for(self, contacts: tuple[Contact, ...]) -> RecoveryLaw:
        names = tuple(c.name for c in contacts)
        pos = [c.position.tolist() for c in contacts]
        nrm = [c.R_world_contact[:, 2].tolist() for c in contacts]
        b = self._built
        if (
            self._law is None
            or b is None
            or b[0] != names
            or contacts_moved(pos, nrm, b, self.gains)
        ):
            if self._law is None:
                self._law = RecoveryLaw.for_contacts(contacts, self.law_gains)
            else:
                self._law = self._law.with_contacts(contacts)
            self._built = (names, pos, nrm)
            self.rebuilds += 1
        return self._law

    def _realiser_for(self, law: RecoveryLaw, hip: bool, height: bool) -> AnkleQp:
        """The realisation QP of this contact set (rebuilt with the ankle QP).

        The ankle QP's matrices (eqs. 64–65) with the whole-body QP's CoM-task weights:
        Q1 : Q2 : Q3 = w_force_xy : w_force_z : w_torque (physical units; the AnkleQp's
        scaled weights carry the same ratios), all as weighted residuals. A strategy that
        is off makes its residual ``STRICT`` times dearer.
        """
        r = self._realiser  # holds the law itself: an id() of a freed law can be reused
        if r is None or r[0] is not law or r[1] != (hip, height):
            w = self.wbc_gains
            q_fz = w.w_force_z * (1.0 if height else STRICT)
            q_tau = w.w_torque * (1.0 if hip else STRICT)
            weights = AnkleQpWeights(
                ecmp=1.0,
                vertical=q_fz / w.w_force_xy,
                torque=q_tau / w.w_force_xy,
                orthogonal=1.0,  # unused: no direction task
                regularization=self.gains.realise_regularization,
            )
            qp = AnkleQp(
                law.ankle_qp.contacts,
                law.ankle_qp.kinds,
                weights,
                equalities="residual",
                snap_m=0.0,
            )
            r = self._realiser = (law, (hip, height), qp)
        return r[2]

    def __call__(
        self,
        est: Estimate,
        ref: Reference,
        contacts: Sequence[Contact],
        boundary_direction_xy: np.ndarray | None = None,
    ) -> BalanceOutput:
        """One tick: τ_c (95–97), law (63–74), the realisable (τ_c, e_z), f_cmd (94)."""
        g = self.gains
        c = est.centroidal
        law = self._law_for(tuple(contacts))
        # eq. (95): τ_c = τ_ff + τ_imp. τ_ff (eq. 96) = M*_ω ẍ^d + C*_ω ẋ^d of the
        # whole-body reference; the scenarios' reference posture is a rest posture
        # (ẍ^d = ẋ^d = 0 for the base and arms), so τ_ff = 0 exactly. τ_imp: eq. (97)
        # (+ k_l l_c if k_l > 0, which eq. 97 does not have).
        tau_imp = base_torque_command(
            est.R_base, est.omega_world, ref.R_base_ref, c.l_c, g.k_rot, g.d_rot, g.k_l
        )
        tau_ff = np.zeros(3)
        tau_c = tau_ff + tau_imp
        if g.ankle_torque == "impedance":
            tau_law = tau_c
        elif g.ankle_torque == "assisting":
            tau_law = tau_ff + assisting_torque(tau_imp, c.dcm - ref.dcm_desired)
        else:  # "feedforward": the ankle set at τ_ff (constant angular momentum, sec. 4.2.1)
            tau_law = tau_ff
        cmd = law.step(c.com, ref.b, ref.mass, c.dcm, ref.dcm_desired, ref.ecmp_desired, tau_law)
        if cmd.fallback:
            self.fallbacks += 1
        e_cmd = cmd.e_cmd
        f = cmd.force_cmd_n  # = com_force_command(x, e_cmd, m, b), eq. (94), computed by the law
        if g.realise and (
            cmd.phase == "hip_height" or cmd.fallback or tau_law.tolist() != tau_c.tolist()
        ):  # list comparison: np.array_equal (NaN ≠ NaN), without its overhead
            hip, height = self.strategies.hip, self.strategies.height
            target = tau_c
            if not hip and cmd.phase == "hip_height":
                # height variation alone: the torque stays the law's (no hip strategy)
                target, tau_c = tau_law, tau_law
            hip_free = hip or cmd.phase != "hip_height"
            res = self._realisable(est, ref, law, e_cmd, target, hip_free, height)
            if res is not None:
                tau_c, e_z = res
                if g.realise_height:
                    e_cmd = np.array([e_cmd[0], e_cmd[1], e_z])
                    f = com_force_command(c.com, e_cmd, ref.mass, ref.b)
        boundary = None
        a = boundary_direction_xy
        if a is not None and norm(a) > 1e-9:
            a = np.asarray(a, float) / norm(a)
            e_d = np.asarray(ref.ecmp_desired, float)[:2]
            res_b = law.ankle_qp.solve(
                c.com,
                ref.b,
                ref.mass,
                e_d + a,
                e_d,
                orthogonal_direction(a),
                float(cmd.e_cmd[2]),
                tau_law,
            )
            boundary = res_b.e_ankle_xy if res_b.ok else cmd.e_ankle_xy
        vdot = (cmd.vdot_nom, cmd.vdot_ankle, cmd.vdot_hhv, cmd.vdot_cmd)
        return BalanceOutput(
            e_cmd,
            f,
            tau_c,
            cmd.e_nom,
            cmd.e_ankle_xy,
            vdot,
            cmd.phase,
            cmd.fallback,
            boundary,
            tau_c_law=tau_law,
            tau_c_imp=tau_imp,
            e_z_law=float(cmd.e_cmd[2]),
        )

    def _realisable(
        self,
        est: Estimate,
        ref: Reference,
        law: RecoveryLaw,
        e_cmd: np.ndarray,
        tau: np.ndarray,
        hip: bool,
        height: bool,
    ) -> tuple[np.ndarray, float] | None:
        """(τ_c, e_z) the whole-body QP's CoM task realises with e_cmd,xy (None: QP failed).

        min  w_xy ‖Δf_xy‖² + w_z Δf_z² + w_τ ‖τ_c − τ‖² + w_r ‖w‖²  over the contact
        wrenches w inside the contact constraints (2)–(7), Δf the CoM-force residual
        against eq. (94) at (e_cmd,xy, e_z_cmd), τ_c by eq. (59): the CoM-force and
        torque part of the whole-body QP (wbc/problem.py, cf. eq. 98–99) without the
        kinematics. Commanding its (τ_c, e_z) hands the whole-body QP a CoM wrench its
        contacts can produce, so it realises it instead of trading it off.
        """
        qp = self._realiser_for(law, hip, height)
        res = qp.solve(
            est.centroidal.com,
            ref.b,
            ref.mass,
            e_cmd[:2],
            e_cmd[:2],
            None,
            float(e_cmd[2]),
            tau,
        )
        if not res.ok:
            return None
        self.realisations += 1
        return np.asarray(tau, float) + res.tau_c_residual_nm, float(e_cmd[2] + res.e_z_residual_m)
