"""Quantities recomputed from logged frames: the recovery law (eqs. 63-74) re-run post hoc.

Logs carry the law's outputs (e_nom, e_ankle, e_cmd, V̇) per tick; re-running
:class:`~ecmp_viz.control.recovery.RecoveryLaw` on the logged state (contacts,
CoM, ξ, ξ^d, e^d and the commanded e_z, τ_c) gives the same quantities and
those the log lacks — Δe_ankle = e_ankle − e^d (eq. 66) and Δe_hhv (eq. 72).

Known gap: since the recovery law commands the realisable CoM wrench (issue #15.2,
:mod:`ecmp_viz.control.balance_law`), the logged τ_c and e_z are the realised ones,
while the ankle QP saw ``BalanceOutput.tau_c_law`` / ``e_z_law``, which the log does
not carry yet; where they differ (the hip phase, the assisting-torque cut) the re-run
differs from the logged e_ankle by millimetres (``tests/test_figures.py`` marks it).
``tests/test_figures.py`` holds the re-run against the logged values.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ecmp_viz.control.recovery import RecoveryCommand, RecoveryGains, RecoveryLaw
from ecmp_viz.figures.data import LogSeries


@dataclass(frozen=True)
class LawRerun:
    """The law re-run on frame i of a log.

    Attributes:
        command: the law's output.
        delta_e_ankle_xy: Δe_ankle = e_ankle − e^d (eq. 66) [m].
        delta_e_hhv_xy: Δe_hhv (eq. 72) [m].
    """

    command: RecoveryCommand
    delta_e_ankle_xy: np.ndarray
    delta_e_hhv_xy: np.ndarray


def rerun_law(s: LogSeries, i: int, gains: RecoveryGains | None = None) -> LawRerun:
    """Run the recovery law on frame i's logged state (the commanded e_z, τ_c as inputs)."""
    fr = s.inputs[i].frame
    if gains is None:
        gains = RecoveryGains(
            k_nom_per_s=s.gains.get("k_nom", 4.0), k_hhv_per_s=s.gains.get("k_hhv", 1.0)
        )
    law = RecoveryLaw.for_contacts(fr.contacts, gains)
    cmd = law.step(
        s.com[i],
        s.b,
        s.mass,
        s.dcm[i],
        s.dcm_desired[i],
        s.ecmp_desired[i],
        s.tau_c_cmd[i],
        e_z_cmd_m=float(s.e_z_cmd[i]),
    )
    return LawRerun(cmd, cmd.e_ankle_xy - s.ecmp_desired[i, :2], np.asarray(cmd.delta_e_hhv_xy))
