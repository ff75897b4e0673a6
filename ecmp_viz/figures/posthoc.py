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
the assisting-torque cut acts (centimetres of e_ankle in exp. #1).

The law's contacts: the simulation's law keeps the ankle QP built on one contact set
until a contact moves by more than ``rebuild_m`` or turns by more than ``rebuild_rad``
(:func:`~ecmp_viz.control.balance_law.contacts_moved`), so it may see contact poses a
few millimetres older than the logged ones. :func:`law_contact_frames` replays that
rule on the logged frames. It is exact when no rebuild falls between two logged frames
(else the law's contacts are those of an unlogged tick) and the logged active contacts
(measured normal force > 1 N) are the law's (scheduled) ones, which they are not while
a foot lifts or lands or the robot falls. Bundled demo logs (100 Hz): experiments #1 and
#4 reproduce the logged e_ankle to ≤ 1e-16 m (one build); on the roller board (feet
riding the board, ~300 rebuilds) to ~2 mm. ``tests/test_figures.py`` holds the re-run
against the logged values.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ecmp_viz.control.balance_law import RecoveryBalanceGains, contacts_moved
from ecmp_viz.control.recovery import RecoveryCommand, RecoveryGains, RecoveryLaw
from ecmp_viz.errors import EcmpVizError
from ecmp_viz.figures.data import LogSeries


class PosthocError(EcmpVizError, ValueError):
    """A re-run asked for contacts the log does not have (names the log and frame)."""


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


def law_contact_frames(s: LogSeries, rebuild: RecoveryBalanceGains | None = None) -> np.ndarray:
    """Per frame, the frame whose contacts the law's ankle QP was built on (N,) ints;
    −1 where the law's contacts are not among the logged ones.

    Replays :meth:`ecmp_viz.control.balance_law.RecoveryBalance._law_for` on the logged
    frames: a new build when the set of contact names changes or a contact moved by
    more than ``rebuild.rebuild_m`` / turned by more than ``rebuild.rebuild_rad`` since
    the last build (default: the simulation's :class:`RecoveryBalanceGains`).

    The law is given the scheduled contacts (``Controller.world_contacts``), the log the
    measured ones (active above 1 N): a frame where a contact of the last build reads
    unloaded while the schedule keeps it (it is not ``swing_foot``), e.g. MuJoCo's
    one-tick zero normal force on a loaded sole, keeps the last build — unless that
    contact moved by more than ``rebuild_m`` (``LogSeries.foot_pos``): the law then
    rebuilt on a pose the log does not give (−1, until the logged set is whole again).
    """
    g = rebuild or RecoveryBalanceGains()
    out = np.zeros(len(s), dtype=np.int64)
    built: tuple[tuple[str, ...], list, list] | None = None
    j, lost = 0, False
    for i, inp in enumerate(s.inputs):
        cs = inp.frame.contacts
        names = tuple(c.name for c in cs)
        if built is not None and set(names) < set(built[0]):
            if s.swing_foot[i] not in set(built[0]) - set(names):  # scheduled, unloaded
                for n, p0 in zip(built[0], built[1]):
                    p = s.foot_pos[n][i] if n in s.foot_pos else p0
                    lost = lost or float(np.max(np.abs(np.subtract(p, p0)))) > g.rebuild_m
                out[i] = -1 if lost else j
                continue
        pos = [c.position.tolist() for c in cs]
        nrm = [c.R_world_contact[:, 2].tolist() for c in cs]
        if lost or built is None or built[0] != names or contacts_moved(pos, nrm, built, g):
            built, j, lost = (names, pos, nrm), i, False
        out[i] = j
    return out


def rerun_law(
    s: LogSeries, i: int, gains: RecoveryGains | None = None, contacts_from: int | None = None
) -> LawRerun:
    """Run the recovery law on frame i's logged state with the e_z, τ_c the law saw
    (:meth:`LogSeries.law_section`) and the contacts of frame ``contacts_from`` (default i; the
    law's own: :func:`law_contact_frames`)."""
    if contacts_from is not None and contacts_from < 0:
        raise PosthocError(f"{s.name}: frame {i}: the law's contacts are not in the log")
    fr = s.inputs[i if contacts_from is None else contacts_from].frame
    if gains is None:
        gains = RecoveryGains(
            k_nom_per_s=s.gains.get("k_nom", 4.0),
            k_hhv_per_s=s.gains.get("k_hhv", 1.0),
            hhv_enabled=s.hhv_enabled,
        )
    law = RecoveryLaw.for_contacts(fr.contacts, gains)
    e_z, tau, _ = s.law_section(i)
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
