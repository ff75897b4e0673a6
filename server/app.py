"""The ecmp-viz web app: a viser server showing frames, their eCMP sets and what-if sliders.

``ecmp-viz`` (= ``ecmp-viz serve``) calls :func:`serve`, which blocks until
Ctrl-C. Tests and benchmarks use the non-blocking :func:`start` / :class:`App`.

Threads: viser runs GUI callbacks in its thread pool; they only record the
requested state and call :meth:`LatestWorker.request`. One worker thread
computes the sets and redraws, so a slider drag never queues up
computations and the scene always ends at the newest value.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import viser

from ecmp_viz.geometry.frame import Frame
from ecmp_viz.geometry.sets import FrameSets, compute_sets
from ecmp_viz.scenario import Scenario, load_scenarios
from server import colors
from server.panels import ExplorerPanel
from server.scene import FrameView
from server.whatif import (
    Overrides,
    SetSummary,
    apply_overrides,
    nominal_ecmp,
    summarize,
    summary_markdown,
)
from server.worker import LatestWorker

_log = logging.getLogger(__name__)

#: The bundled scenarios shown by the explorer.
SCENARIO_DIR = Path(__file__).resolve().parent.parent / "assets" / "scenarios"
#: Initial camera: front-right, above, looking at the feet and the CoM [m].
CAMERA_POSITION = (1.3, -1.6, 1.35)
CAMERA_LOOK_AT = (0.05, -0.05, 0.35)
CAMERA_FOV_RAD = 0.75
_CACHE_SIZE = 256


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
    """

    name: str
    frame: Frame
    sets: FrameSets
    summary: SetSummary
    overrides: Overrides
    version: int
    compute_s: float
    draw_s: float


def bundled_scenarios(directory: Path = SCENARIO_DIR) -> dict[str, Scenario]:
    """Every scenario of ``directory/*.json`` by name (file stem when unnamed)."""
    out: dict[str, Scenario] = {}
    for path in sorted(directory.glob("*.json")):
        for i, s in enumerate(load_scenarios(path)[0]):
            name = s.name or (path.stem if i == 0 else f"{path.stem}[{i}]")
            out[name] = s
    return out


class App:
    """The viewer: scene, explorer panel and render worker around one viser server.

    Args:
        host: interface to bind (127.0.0.1 by default: never all interfaces
            unless asked).
        port: TCP port (0 is not supported by viser; pick a free one).
        scenarios: scenarios for the explorer dropdown (default: the bundled ones).
        verbose: let viser print its banner.
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 8080,
        scenarios: dict[str, Scenario] | None = None,
        verbose: bool = False,
    ) -> None:
        self.scenarios = dict(scenarios) if scenarios is not None else bundled_scenarios()
        if not self.scenarios:
            raise ValueError("no scenarios to show")
        self.server = viser.ViserServer(host=host, port=port, verbose=verbose)
        self.server.gui.configure_theme(control_width="large", show_logo=False)
        scene = self.server.scene
        scene.set_up_direction("+z")
        scene.add_grid(
            "/floor",
            width=4.0,
            height=4.0,
            cell_size=0.1,
            section_size=0.5,
            cell_color=(215, 215, 215),
            section_color=(160, 160, 160),
        )
        self.server.initial_camera.position = CAMERA_POSITION
        self.server.initial_camera.look_at = CAMERA_LOOK_AT
        self.server.initial_camera.fov = CAMERA_FOV_RAD
        self.view = FrameView(scene)
        self._lock = threading.Lock()
        self._name = next(iter(self.scenarios))
        self._overrides = Overrides()
        self._cache: OrderedDict[tuple[object, ...], FrameSets] = OrderedDict()
        self._version = 0
        self.current: Rendered | None = None
        self.panel = ExplorerPanel(
            self.server.gui,
            list(self.scenarios),
            on_scenario=self.select_scenario,
            on_overrides=self.set_overrides,
            on_reset=self.reset_overrides,
            on_layer=self.set_layer,
        )
        self._worker = LatestWorker(self._render)
        self.select_scenario(self._name)

    # ------------------------------------------------------------- control
    @property
    def url(self) -> str:
        """http://host:port of the server."""
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    @property
    def scenario(self) -> Scenario:
        """The scenario shown (before overrides)."""
        return self.scenarios[self._name]

    def select_scenario(self, name: str) -> int:
        """Show a scenario with its own values (overrides reset); returns a ticket."""
        if name not in self.scenarios:
            raise KeyError(f"unknown scenario {name!r}; valid: {', '.join(self.scenarios)}")
        with self._lock:
            self._name = name
            self._overrides = Overrides()
        s = self.scenarios[name]
        with self.panel.quiet():
            self.panel.scenario.value = name
        self.panel.show_frame_values(s.frame)
        self.panel.description.content = _description(s)
        return self._worker.request()

    def set_overrides(self, overrides: Overrides) -> int:
        """Override e_z / τ_c / μ of the shown frame and recompute every set."""
        with self._lock:
            self._overrides = overrides
        return self._worker.request()

    def reset_overrides(self) -> int:
        """Back to the scenario's own values."""
        return self.select_scenario(self._name)

    def set_layer(self, layer: str, visible: bool) -> None:
        """Show or hide one layer of the scene."""
        self.view.set_visible(layer, visible)

    def wait_idle(self, ticket: int | None = None, timeout: float = 10.0) -> bool:
        """Block until the redraw for ``ticket`` (default: the latest request) is done."""
        return self._worker.wait(ticket, timeout)

    def stop(self) -> None:
        """Stop the render worker and the server."""
        self._worker.stop()
        self.server.stop()

    # -------------------------------------------------------------- render
    def sets_for(
        self, name: str, scenario: Scenario, overrides: Overrides
    ) -> tuple[Frame, FrameSets, float]:
        """The (overridden) frame and its sets, from the cache when computed before."""
        frame = apply_overrides(scenario.frame, overrides)
        key = (name, overrides)
        with self._lock:
            sets = self._cache.get(key)
            if sets is not None:
                self._cache.move_to_end(key)
                return frame, sets, 0.0
        t0 = time.perf_counter()
        sets = compute_sets(frame, constraints=scenario.constraints)
        dt = time.perf_counter() - t0
        with self._lock:
            self._cache[key] = sets
            while len(self._cache) > _CACHE_SIZE:
                self._cache.popitem(last=False)
        return frame, sets, dt

    def _render(self) -> None:
        with self._lock:
            name, overrides = self._name, self._overrides
        scenario = self.scenarios[name]
        frame, sets, compute_s = self.sets_for(name, scenario, overrides)
        self.draw(name, scenario, frame, sets, overrides, compute_s)

    def draw(
        self,
        name: str,
        scenario: Scenario,
        frame: Frame,
        sets: FrameSets,
        overrides: Overrides,
        compute_s: float = 0.0,
    ) -> Rendered:
        """Update the scene and the numbers panel for a frame and its sets."""
        t0 = time.perf_counter()
        summary = summarize(frame, sets, scenario.k_nom)
        e_nom = nominal_ecmp(frame, scenario.k_nom)
        with self.server.atomic():
            self.view.draw(frame, sets, e_nom)
        self.panel.numbers.content = summary_markdown(name, frame, summary, colors.SET_LABELS)
        self._version += 1
        r = Rendered(
            name=name,
            frame=frame,
            sets=sets,
            summary=summary,
            overrides=overrides,
            version=self._version,
            compute_s=compute_s,
            draw_s=time.perf_counter() - t0,
        )
        self.current = r
        return r


def _description(s: Scenario) -> str:
    n_surface = sum(1 for c in s.frame.contacts if c.kind == "surface")
    n_point = len(s.frame.contacts) - n_surface
    parts = [f"{n_surface} surface contact(s)"] + (
        [f"{n_point} point contact(s)"] if n_point else []
    )
    return f"{', '.join(parts)}; constraints: {', '.join(s.constraints)}."


def start(
    host: str = "127.0.0.1",
    port: int = 8080,
    scenarios: dict[str, Scenario] | None = None,
    verbose: bool = False,
) -> App:
    """Start the viewer without blocking; call ``app.stop()`` when done."""
    return App(host=host, port=port, scenarios=scenarios, verbose=verbose)


def serve(log: str | Path | None = None, host: str = "127.0.0.1", port: int = 8080) -> int:
    """Serve the viewer until Ctrl-C (``ecmp-viz serve``).

    Args:
        log: an MCAP log to play; ``None`` shows the scenario explorer.
        host: interface to bind.
        port: TCP port.

    Returns:
        0 after Ctrl-C.
    """
    app = start(host=host, port=port, verbose=False)
    if log is not None:
        _log.warning("log playback is not wired yet; showing the scenario explorer")
    print(f"ecmp-viz: serving on {app.url} (Ctrl-C to stop)", flush=True)
    try:
        while True:
            time.sleep(3600.0)
    except KeyboardInterrupt:
        pass
    finally:
        app.stop()
    return 0


__all__: Sequence[str] = ("App", "Rendered", "bundled_scenarios", "serve", "start")
