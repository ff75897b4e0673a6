"""The section (e_z, τ_c) of the ankle set: the one definition the analysis, the viewer
and the figures share.

The paper's ankle set (sec. 5.1.1) is the feasible set at the vertical eCMP e_z and the
torque τ_c the recovery law commanded: the ankle QP (eq. 64) finds e_ankle in it. Since
the realisable-wrench step of :mod:`ecmp_viz.control.balance_law`, the logged command
(``e_z_cmd_m`` / ``tau_c_cmd_Nm``) is the *realised* one, and the law's own values are
logged beside it (``controller.law``, schema 1.2). :func:`ankle_section` takes the law's
when they are there and finite, else the commanded ones (older logs, other writers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

#: Where the ankle set's section came from: the law's own values or the logged command.
SectionSource = Literal["law", "commanded"]


@dataclass(frozen=True)
class AnkleSection:
    """The section of the ankle set.

    Attributes:
        e_z: vertical eCMP [m].
        tau_c: torque about the CoM (3,) [N·m].
        source: ``"law"`` (the law's own e_z, τ_c) or ``"commanded"`` (the logged,
            realised command: the log carries no law values).
    """

    e_z: float
    tau_c: np.ndarray
    source: SectionSource

    @property
    def from_law(self) -> bool:
        """True when the section is the law's own."""
        return self.source == "law"


def ankle_section(
    e_z_cmd: float,
    tau_c_cmd: np.ndarray | list[float],
    e_z_law: float | None = None,
    tau_c_law: np.ndarray | list[float] | None = None,
) -> AnkleSection:
    """The ankle set's section (sec. 5.1.1): the law's (e_z, τ_c) when both are given and
    finite, else the commanded ones.

    Args:
        e_z_cmd, tau_c_cmd: the logged command [m], [N·m] (realised since issue #15.2).
        e_z_law, tau_c_law: the law's own e_z [m] and τ_c (3,) [N·m] (eqs. 22, 64), or
            None / NaN when not logged.
    """
    if e_z_law is not None and tau_c_law is not None:
        tau = np.asarray(tau_c_law, float)
        if math.isfinite(float(e_z_law)) and tau.shape == (3,) and bool(np.isfinite(tau).all()):
            return AnkleSection(float(e_z_law), tau.copy(), "law")
    return AnkleSection(float(e_z_cmd), np.asarray(tau_c_cmd, float).copy(), "commanded")


def section_summary(sources: list[SectionSource | None]) -> dict[str, object]:
    """summary.json's ``ankle_section``: which section the analysed frames' ankle sets are
    at. ``source``: ``"law"`` / ``"commanded"`` when every frame with an ankle set used
    that one, ``"mixed"`` when both occur, None when no frame has an ankle set;
    ``frames``: the count of each."""
    n_law = sum(s == "law" for s in sources)
    n_cmd = sum(s == "commanded" for s in sources)
    src = (
        None
        if not (n_law or n_cmd)
        else "mixed"
        if n_law and n_cmd
        else "law"
        if n_law
        else "commanded"
    )
    return {"source": src, "frames": {"law": n_law, "commanded": n_cmd}}


def describe(summary: dict[str, object] | None) -> str:
    """One line for the report: which section the ankle set used."""
    if not summary or summary.get("source") is None:
        return "no ankle set (no controller logged)"
    fr = summary.get("frames")
    n = fr if isinstance(fr, dict) else {}
    law, cmd = n.get("law", 0), n.get("commanded", 0)
    if summary["source"] == "law":
        return f"the law's e_z, τ_c (controller.law) at all {law} frames"
    if summary["source"] == "commanded":
        return f"the logged (realised) command e_z, τ_c at all {cmd} frames (no controller.law)"
    return f"the law's e_z, τ_c at {law} frames, the logged command at {cmd} (no controller.law)"
