"""What the whole-body QP returns on a tick it cannot solve: the last solution, decaying.

A tick whose QP is infeasible (daqp exit flag != 1: a contact list that does
not fit the command, a joint at its limit) used to fall back to gravity
compensation with zero contact forces, which throws the robot's weight off its
feet for that tick; a few such ticks in a row and it collapses. Instead the
torques of the last optimal tick are held, their difference to the current
gravity-compensation torque decaying by ``decay`` per failed tick:

    τ_k = clip(h_q + decayᵏ (τ_good − h_q,good), ±τ_max),    k = 1, 2, ...

(h_q: the joint rows of the nonlinear effects h(q, v), gravity and Coriolis; the planned
wrenches and accelerations decay by the same factor). After ``max_ticks``
failed ticks in a row, or when the contact list changed since the last
optimal tick, nothing is held and the old gravity-compensation fallback
applies. Ticks that solve are untouched, so runs without a failure are
bit-identical to what they were.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class HeldSolution:
    """The decayed last solution for one failed tick (fields as :class:`WbcResult`)."""

    tau: np.ndarray
    a: np.ndarray
    wrenches: dict[str, np.ndarray]
    f_realized: np.ndarray
    tau_c_realized: np.ndarray
    ticks: int  # failed ticks in a row, this one included (>= 1)


class FailureHold:
    """Remembers the last optimal solution and hands it out, decaying, on failed ticks.

    Args:
        decay: factor per failed tick on the held torques' deviation from gravity
            compensation (and on the held wrenches), in [0, 1].
        max_ticks: hold for at most this many failed ticks in a row.

    Attributes:
        failures: failed ticks so far (held or not).
        held: failed ticks answered with a held solution.
        streak: current run of consecutive failed ticks.
    """

    def __init__(self, decay: float, max_ticks: int) -> None:
        if not 0.0 <= decay <= 1.0 or max_ticks < 0:
            raise ValueError("decay in [0, 1] and max_ticks >= 0 required")
        self.decay = float(decay)
        self.max_ticks = int(max_ticks)
        self.failures = 0
        self.held = 0
        self.streak = 0
        self._good: tuple | None = None

    def remember(
        self,
        tau: np.ndarray,
        a: np.ndarray,
        wrenches: Mapping[str, np.ndarray],
        f: np.ndarray,
        tau_c: np.ndarray,
        h_q: np.ndarray,
    ) -> None:
        """Store an optimal tick's solution (references: each tick makes new arrays)."""
        self._good = (tau, a, wrenches, f, tau_c, h_q)
        self.streak = 0

    def hold(
        self, frames: tuple[str, ...], h_q: np.ndarray, tau_max: np.ndarray
    ) -> HeldSolution | None:
        """The held solution for a failed tick, or None (nothing to hold: fall back)."""
        self.failures += 1
        self.streak += 1
        good = self._good
        if good is None or self.streak > self.max_ticks:
            return None
        tau, a, wrenches, f, tau_c, h_good = good
        if tuple(wrenches) != frames:
            return None
        s = self.decay**self.streak
        self.held += 1
        return HeldSolution(
            np.clip(h_q + s * (tau - h_good), -tau_max, tau_max),
            s * a,
            {k: s * w for k, w in wrenches.items()},
            s * f,
            s * tau_c,
            self.streak,
        )
