"""GUI panels of the scenario explorer: scenario select, what-if sliders, layers, numbers.

The panel only turns GUI events into calls of the callbacks it is given; the
state lives in :class:`server.app.App`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager

import viser

from ecmp_viz.geometry.frame import Frame
from server.legend import LegendPanel
from server.md import md_text
from server.whatif import E_Z_RANGE, MU_RANGE, TAU_RANGE, Overrides, frame_mu

#: The "log" dropdown's entry for "no log loaded".
NO_LOG = "(none)"
#: Title of the explorer's folder while it shows its scenario.
SCENARIO_FOLDER = "Scenario"
#: The scenario dropdown's entry while a log, a sweep or the live session is shown.
NOT_SHOWN = "— (explorer not shown)"


class ExplorerPanel:
    """Scenario dropdown, what-if sliders, layer toggles and the numbers panel.

    Args:
        gui: the server's GUI API (shared by every browser tab).
        scenario_names: dropdown options.
        on_scenario: called with the selected scenario name.
        on_overrides: called with the slider values as :class:`Overrides`.
        on_reset: called when "reset to scenario" is clicked.
        on_layer: called with (layer, visible).
        on_sweep: called when "play an e_z sweep" is clicked.
        log_names: logs offered in the "log" dropdown (file names of the served directory).
        on_log: called with the selected log's file name.
    """

    def __init__(
        self,
        gui: viser.GuiApi,
        scenario_names: Sequence[str],
        on_scenario: Callable[[str], object],
        on_overrides: Callable[[Overrides], object],
        on_reset: Callable[[], object],
        on_layer: Callable[[str, bool], None],
        on_sweep: Callable[[], object] | None = None,
        log_names: Sequence[str] = (),
        on_log: Callable[[str], object] | None = None,
    ) -> None:
        self._quiet = False
        self._names = tuple(scenario_names)
        self._source: str | None = "?"  # nothing said yet
        self._touched: set[str] = set()
        self._on_overrides = on_overrides
        self.folder = gui.add_folder(SCENARIO_FOLDER, order=1)
        with self.folder:
            self.source = gui.add_markdown("")
            self.scenario = gui.add_dropdown(
                "scenario", list(scenario_names), initial_value=scenario_names[0]
            )
            self.description = gui.add_markdown("")
            self.log: viser.GuiDropdownHandle | None = None
            if log_names:
                self.log = gui.add_dropdown(
                    "log",
                    [NO_LOG, *log_names],
                    initial_value=NO_LOG,
                    hint="play a log of the served directory",
                )
        with gui.add_folder("What-if (paper fig. 10)", order=2):
            self.e_z = gui.add_slider(
                "e_z [m]",
                E_Z_RANGE[0],
                E_Z_RANGE[1],
                0.01,
                0.0,
                hint="height of the horizontal section = vertical eCMP",
            )
            self.tau = [
                gui.add_slider(f"τ_c {a} [N·m]", TAU_RANGE[0], TAU_RANGE[1], 0.5, 0.0)
                for a in "xyz"
            ]
            self.mu = gui.add_slider("μ", MU_RANGE[0], MU_RANGE[1], 0.01, 0.4)
            self.reset = gui.add_button("reset to scenario", icon=viser.Icon.REFRESH)
            self.sweep = gui.add_button(
                "play an e_z sweep",
                icon=viser.Icon.PLAYER_PLAY,
                hint="the scenario's sets from e_z = 0.3 m down to -0.5 m",
            )
        with gui.add_folder("Numbers", order=6):
            self.numbers = gui.add_markdown("")
        # The legend: a floating panel with one row (swatch + checkbox) per layer.
        self.legend = LegendPanel(gui, on_layer)
        self.layers = self.legend.layers

        self.scenario.on_update(  # type: ignore[type-var]
            lambda _: (
                self._quiet or self.scenario.value == NOT_SHOWN or on_scenario(self.scenario.value)
            )
        )
        self.e_z.on_update(lambda _: self._emit("e_z"))
        for s in self.tau:
            s.on_update(lambda _: self._emit("tau_c"))
        self.mu.on_update(lambda _: self._emit("mu"))
        self.reset.on_click(lambda _: on_reset())  # type: ignore[type-var]
        if on_sweep is not None:
            self.sweep.on_click(lambda _: on_sweep())  # type: ignore[type-var]
        if self.log is not None and on_log is not None:
            log = self.log
            log.on_update(lambda _: self._quiet or log.value == NO_LOG or on_log(log.value))  # type: ignore[type-var]

    @contextmanager
    def quiet(self) -> Iterator[None]:
        """Set widget values without firing the callbacks."""
        old, self._quiet = self._quiet, True
        try:
            yield
        finally:
            self._quiet = old

    def show_source(self, source: str | None) -> None:
        """Say what the scene shows: None, the explorer scenario; else e.g. "playback: NAME"
        (the folder then names that, not the last explorer scenario)."""
        if source == self._source:
            return
        self._source = source
        with self.quiet():
            if source is None:
                self.folder.label = SCENARIO_FOLDER
                self.source.content = ""
                self.description.visible = True
                if self.scenario.options[0] == NOT_SHOWN:
                    name = self.scenario.value
                    self.scenario.options = self._names
                    if name in self._names:
                        self.scenario.value = name  # type: ignore[misc]
                return
            self.folder.label = "Showing " + source.split(":")[0]
            self.source.content = (
                f"**Showing {md_text(source)}**; pick a scenario below to go back to the explorer."
            )
            self.description.visible = False
            if self.scenario.options[0] != NOT_SHOWN:
                self.scenario.options = (NOT_SHOWN, *self._names)
            self.scenario.value = NOT_SHOWN  # type: ignore[misc]

    def values(self) -> Overrides:
        """The values of the sliders moved since the last reset, as overrides."""
        t = self._touched
        return Overrides(
            e_z=float(self.e_z.value) if "e_z" in t else None,
            tau_c=tuple(float(s.value) for s in self.tau) if "tau_c" in t else None,  # type: ignore[arg-type]
            mu=float(self.mu.value) if "mu" in t and not self.mu.disabled else None,
        )

    def show_frame_values(self, frame: Frame, keep_overrides: bool = False) -> None:
        """Move the sliders to the frame's own values without firing callbacks.

        Args:
            frame: the logged / scenario frame.
            keep_overrides: leave the sliders the user moved (during playback);
                otherwise forget every override (reset, new scenario).
        """
        if not keep_overrides:
            self._touched.clear()
        t = self._touched
        with self.quiet():
            if "e_z" not in t:
                self.e_z.value = _clip(frame.e_z, E_Z_RANGE)  # type: ignore[misc]
            if "tau_c" not in t:
                for s, v in zip(self.tau, frame.tau_c):
                    s.value = _clip(float(v), TAU_RANGE)  # type: ignore[misc]
            mu = frame_mu(frame)
            self.mu.disabled = mu is None
            if mu is not None and "mu" not in t:
                self.mu.value = _clip(mu, MU_RANGE)  # type: ignore[misc]

    def show_overrides(self, ov: Overrides) -> None:
        """Move the sliders to overrides set from code (no callbacks); they count as moved."""
        with self.quiet():
            if ov.e_z is not None:
                self._touched.add("e_z")
                self.e_z.value = _clip(ov.e_z, E_Z_RANGE)  # type: ignore[misc]
            if ov.tau_c is not None:
                self._touched.add("tau_c")
                for s, v in zip(self.tau, ov.tau_c):
                    s.value = _clip(float(v), TAU_RANGE)  # type: ignore[misc]
            if ov.mu is not None and not self.mu.disabled:
                self._touched.add("mu")
                self.mu.value = _clip(ov.mu, MU_RANGE)  # type: ignore[misc]

    def _emit(self, field: str) -> None:
        if not self._quiet:
            self._touched.add(field)
            self._on_overrides(self.values())


def _clip(x: float, rng: tuple[float, float]) -> float:
    return float(min(max(x, rng[0]), rng[1]))
