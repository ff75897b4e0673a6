"""Which reaction strategies the whole-body QP may use, and their CLI spelling."""

from __future__ import annotations

from dataclasses import dataclass

from ecmp_viz.wbc.tasks import WbcInputError


@dataclass(frozen=True)
class Strategies:
    """Which reaction strategies the QP may use (the ankle strategy is always on).

    Attributes:
        hip: allow a torque about the CoM different from τ_c_cmd (angular momentum).
        height: allow a vertical CoM force different from f_cmd,z (height variation).
        step: the step strategy (eqs. 75–78): touchdown adjustment while walking,
            step-in-place trigger while standing (``ecmp_viz.sim.walking``; scenarios
            without a walk config stand still whatever the flag).
    """

    hip: bool = True
    height: bool = True
    step: bool = False

    @property
    def hhv(self) -> bool:
        """The hip/height branch of the recovery law (eq. 74) is on."""
        return self.hip or self.height

    @property
    def names(self) -> tuple[str, ...]:
        """The enabled strategies, ankle first (for logs)."""
        flags = (("hip", self.hip), ("height", self.height), ("step", self.step))
        return ("ankle", *(n for n, on in flags if on))

    @classmethod
    def parse(cls, text: str) -> Strategies:
        """From the CLI comma list: ankle, hip, height, step, hhv (= hip,height), all."""
        names = {s.strip() for s in str(text).split(",") if s.strip()}
        valid = ("ankle", "hip", "height", "step", "hhv", "all")
        if not names or not names <= set(valid):
            bad = sorted(names - set(valid)) or [text]
            raise WbcInputError(f"--strategies: unknown {bad}; valid: {', '.join(valid)}")
        if "hhv" in names or "all" in names:
            names |= {"hip", "height"}
        if "all" in names:
            names.add("step")
        return cls(hip="hip" in names, height="height" in names, step="step" in names)


#: The default switches (hip and height on, no stepping).
ALL_BALANCE = Strategies()
