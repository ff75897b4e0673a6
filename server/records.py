"""Small records of the app: what was drawn, the bundled scenarios, their one-line description."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ecmp_viz.geometry.frame import Frame
from ecmp_viz.geometry.sets import FrameSets
from ecmp_viz.scenario import Scenario, load_scenarios
from server.md import md_text
from server.whatif import Overrides, SetSummary

#: The bundled scenarios shown by the explorer.
SCENARIO_DIR = Path(__file__).resolve().parent.parent / "assets" / "scenarios"


@dataclass(frozen=True)
class Rendered:
    """What the scene shows after the latest redraw.

    Attributes:
        name: scenario (or playback frame) name.
        frame: the frame after what-if overrides.
        sets: its sets.
        summary: the numbers of the text panel.
        overrides: the active overrides.
        version: increases with every redraw.
        compute_s: time spent computing sets (0 when cached) [s].
        draw_s: time spent updating the scene and panels [s].
        index: playback frame index (None in explorer mode).
    """

    name: str
    frame: Frame
    sets: FrameSets
    summary: SetSummary
    overrides: Overrides
    version: int
    compute_s: float
    draw_s: float
    index: int | None = None


def bundled_scenarios(directory: Path = SCENARIO_DIR) -> dict[str, Scenario]:
    """Every scenario of ``directory/*.json`` by name (file stem when unnamed)."""
    out: dict[str, Scenario] = {}
    for path in sorted(directory.glob("*.json")):
        for i, s in enumerate(load_scenarios(path)[0]):
            name = s.name or (path.stem if i == 0 else f"{path.stem}[{i}]")
            out[name] = s
    return out


def describe(s: Scenario) -> str:
    """One line under the scenario dropdown: contacts and constraints."""
    n_surface = sum(1 for c in s.frame.contacts if c.kind == "surface")
    n_point = len(s.frame.contacts) - n_surface
    parts = [f"{n_surface} surface contact(s)"] + (
        [f"{n_point} point contact(s)"] if n_point else []
    )
    return f"{', '.join(parts)}; constraints: {md_text(', '.join(s.constraints))}."
