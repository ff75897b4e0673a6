"""The balance-law interface and the laws the controller can run.

A balance law maps the tick's estimate, reference and active contacts (in the
world) to a :class:`~ecmp_viz.control.state.BalanceOutput`: e_cmd, f_cmd
(eq. 94), τ_c_cmd (eq. 95) and what it computed on the way (e_nom, e_ankle,
the V̇ of eqs. 49, 67, 68, the phase of eq. 74). Implementations:

- :class:`ecmp_viz.control.balance_law.RecoveryBalance`: the paper's law
  (eqs. 63–74); with ``hhv_enabled=False`` the ankle-only variant (e_cmd stays
  at e_ankle, :func:`law_for` with ``hhv=False``);
- :class:`StandinBalance`: the constant-gain DCM law of eq. (22) with the
  V̇ it implies (no ankle QP, no phases).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from ecmp_viz.control.balance_law import RecoveryBalance, RecoveryBalanceGains
from ecmp_viz.control.dcm import lyapunov_rate, lyapunov_rate_of_gain
from ecmp_viz.control.state import BalanceOutput, Estimate, Reference
from ecmp_viz.errors import EcmpVizError
from ecmp_viz.geometry.contacts import Contact
from ecmp_viz.wbc.balance import DcmBalance
from ecmp_viz.wbc.strategies import Strategies
from ecmp_viz.wbc.tasks import WbcGains

#: Names of the laws :func:`law_for` builds.
BALANCE_LAWS = ("recovery", "standin")


class BalanceLaw(Protocol):
    """What the controller calls once per tick.

    Attributes:
        reports_boundary: the law answers ``boundary_direction_xy`` with
            ``BalanceOutput.e_ankle_boundary_xy`` (the step strategy's Δe_ankle,
            eqs. 66, 77, then uses the feasible-set boundary).
    """

    reports_boundary: bool

    def __call__(
        self,
        est: Estimate,
        ref: Reference,
        contacts: Sequence[Contact],
        boundary_direction_xy: np.ndarray | None = None,
    ) -> BalanceOutput:
        """One tick of the law."""
        ...


@dataclass
class StandinBalance:
    """The stand-in law: e_cmd of eq. (22), f_cmd of eq. (94), τ_c_cmd of eq. (97).

    V̇ for K_ξ = k I (eq. 49 with the eCMP of eq. 22):
    V̇_nom = −k Δξ·Δξ, and V̇_ankle = V̇_cmd = (Δξ·Δξ − Δξ·Δe)/b with
    Δe = e_cmd − e^d (the law commands no separate ankle eCMP; V̇_hhv = NaN).
    """

    law: DcmBalance
    reports_boundary: bool = False

    def __call__(
        self,
        est: Estimate,
        ref: Reference,
        contacts: Sequence[Contact],
        boundary_direction_xy: np.ndarray | None = None,
    ) -> BalanceOutput:
        """One tick (contacts and the boundary direction are not used)."""
        c = est.centroidal
        out = self.law.command(
            c.com,
            c.dcm,
            ref.dcm_desired,
            ref.ecmp_desired,
            ref.b,
            ref.mass,
            est.R_base,
            est.omega_world,
            ref.R_base_ref,
            c.l_c,
        )
        dxi = (c.dcm - ref.dcm_desired)[:2]
        de = (out.e_cmd - ref.ecmp_desired)[:2]
        v_nom = lyapunov_rate_of_gain(dxi, self.law.k_dcm)  # eq. (51)
        v_cmd = lyapunov_rate(dxi, de, ref.b)  # eq. (49)
        vd = (v_nom, v_cmd, np.nan, v_cmd)
        return replace(out, vdot=vd, e_ankle_xy=out.e_cmd[:2])


class BalanceLawError(EcmpVizError, ValueError):
    """Unknown balance-law name."""


def law_for(
    name: str,
    k_nom: float,
    k_hhv: float,
    k_dcm: float,
    hhv: bool = True,
    strategies: Strategies | None = None,
    wbc_gains: WbcGains | None = None,
) -> BalanceLaw:
    """The law called ``name`` (one of :data:`BALANCE_LAWS`).

    Args:
        name: "recovery" (eqs. 63–74) or "standin" (eq. 22).
        k_nom, k_hhv: k_ξ,nom and k_ξ,hhv of the recovery law [1/s].
        k_dcm: the stand-in law's DCM gain [1/s].
        hhv: the recovery law's hip/height branch (False: the ankle-only variant).
        strategies, wbc_gains: the whole-body QP's strategy switches and gains, for the
            recovery law's realisation QP (None: defaults).

    Raises:
        BalanceLawError: unknown name.
    """
    if name == "recovery":
        gains = RecoveryBalanceGains(k_nom_per_s=k_nom, k_hhv_per_s=k_hhv)
        return RecoveryBalance(gains, hhv_enabled=hhv, strategies=strategies, wbc_gains=wbc_gains)
    if name == "standin":
        return StandinBalance(DcmBalance(k_dcm=k_dcm))
    raise BalanceLawError(f"balance law {name!r} not in {BALANCE_LAWS}")
