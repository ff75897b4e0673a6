"""Quantities recomputed from logged frames: the recovery law (eqs. 63-74) re-run post hoc.

Logs carry the law's outputs (e_nom, e_ankle, e_cmd, V̇) per tick; re-running
:class:`~ecmp_viz.control.recovery.RecoveryLaw` on the logged state (contacts,
CoM, ξ, ξ^d, e^d and the e_z, τ_c the law saw) gives the same quantities and
those the log lacks — Δe_ankle = e_ankle − e^d (eq. 66) and Δe_hhv (eq. 72).

The law's inputs: since the recovery law commands the realisable CoM wrench (issue
#15.2, :mod:`ecmp_viz.control.balance_law`), the logged ``tau_c_cmd`` / ``e_z_cmd`` are
the realisation QP's, not what the ankle QP (64) saw; logs written since schema 1.2
carry those too (``controller.law``: ``BalanceOutput.tau_c_law`` / ``e_z_law``), and
the re-run uses them. Older logs (and other writers) lack them: the re-run then falls
back on the commanded values, which differ from the law's in the hip phase and where
the assisting-torque cut acts (millimetres of e_ankle). ``tests/test_figures.py`` holds
the re-run against the logged values.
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


def law_inputs(s: LogSeries, i: int) -> tuple[np.ndarray, float, bool]:
    """(τ_c, e_z, from_law) the law saw at frame i: ``controller.law``'s when logged
    (from_law True), else the commanded ones (older logs)."""
    tau, e_z = s.tau_c_law[i], float(s.e_z_law[i])
    if np.isfinite(tau).all() and np.isfinite(e_z):
        return np.asarray(tau, float), e_z, True
    return np.asarray(s.tau_c_cmd[i], float), float(s.e_z_cmd[i]), False


def rerun_law(s: LogSeries, i: int, gains: RecoveryGains | None = None) -> LawRerun:
    """Run the recovery law on frame i's logged state with the e_z, τ_c the law saw
    (:func:`law_inputs`)."""
    fr = s.inputs[i].frame
    if gains is None:
        gains = RecoveryGains(
            k_nom_per_s=s.gains.get("k_nom", 4.0), k_hhv_per_s=s.gains.get("k_hhv", 1.0)
        )
    law = RecoveryLaw.for_contacts(fr.contacts, gains)
    tau, e_z, _ = law_inputs(s, i)
    cmd = law.step(
        s.com[i],
        s.b,
        s.mass,
        s.dcm[i],
        s.dcm_desired[i],
        s.ecmp_desired[i],
        tau,
        e_z_cmd_m=e_z,
    )
    return LawRerun(cmd, cmd.e_ankle_xy - s.ecmp_desired[i, :2], np.asarray(cmd.delta_e_hhv_xy))
