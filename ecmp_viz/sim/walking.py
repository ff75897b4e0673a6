"""Walking and stepping scenarios: run by the one :class:`~ecmp_viz.sim.simulation.Simulation`.

The gait (contact switching, swing foot, step strategy of eqs. 75–78, the
step-in-place trigger of sec. 5.2.2) lives in the controller:
:class:`ecmp_viz.control.scheduler.GaitScheduler`, built when a scenario has a
``walk`` config. This module keeps the older entry points.
"""

from __future__ import annotations

from typing import Any

from ecmp_viz.sim.runner import ScenarioConfig
from ecmp_viz.sim.simulation import Simulation

#: The older name of a simulation of a walking scenario (the same class).
WalkingSimulation = Simulation


def simulation_for(config: ScenarioConfig, **kw: Any) -> Simulation:
    """The simulation of ``config`` (walking or standing: one class)."""
    return Simulation(config, **kw)
