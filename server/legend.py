"""The legend: a floating panel, always in view, one row per layer (swatch + checkbox).

Each row is the layer's viser checkbox; the page script (:mod:`server.bridge`)
puts the layer's colour swatch in front of its label, from the JSON map in a
hidden ``data-ecmp-swatches`` element of the panel (label → colours, style).
The less used layers (contacts, section plane, robot, 3D volume and cones)
sit in a folder of the same panel, collapsed.

The panel also holds the hover read-out (:mod:`server.readout`): what lies
under the pointer on the section plane.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping

import viser

from server import colors
from server.cones_view import CONE_LAYERS
from server.html import esc
from server.scene import LAYERS

#: Swatch style of a layer: "line" (a polygon's edge), "fill", "dash", "dot" (points).
Swatch = tuple[tuple[colors.RGB, ...], str]

#: Layers shown in the panel's first rows (the rest go into "more layers").
MAIN_LAYERS: tuple[str, ...] = (
    *colors.SET_LABELS,
    "convergence",
    "points",
    "push",
    "touchdown",
)
#: Off by default (slow or busy).
OFF_BY_DEFAULT = frozenset({"volume", *CONE_LAYERS})


def swatches() -> dict[str, Swatch]:
    """The swatch of every layer that has a colour."""
    out: dict[str, Swatch] = {k: ((rgb,), "line") for k, rgb in colors.SET_COLORS.items()}
    out["ankle"] = ((colors.SET_COLORS["ankle"],), "dash")
    out["recovering"] = ((colors.SET_COLORS["recovering"],), "fill")
    out["feasible"] = ((colors.SET_COLORS["feasible"],), "line")
    out["convergence"] = ((colors.CONVERGENCE,), "line")
    out["points"] = ((colors.COM, colors.DCM, colors.ECMP), "dot")
    out["push"] = ((colors.PUSH,), "line")
    out["touchdown"] = ((colors.TOUCHDOWN_PLANNED, colors.TOUCHDOWN_ADJUSTED), "dot")
    for k in CONE_LAYERS:
        out[k] = ((colors.SET_COLORS[k.removeprefix("cone_")],), "fill")
    return out


#: Short checkbox labels of the legend rows (the long names are the checkbox hints).
SHORT_LABELS: dict[str, str] = {
    "cop": "CoP",
    "friction": "friction",
    "torsion_upper": "torsion upper",
    "torsion_lower": "torsion lower",
    "feasible": "feasible (all)",
    "ankle": "ankle set",
    "recovering": "recovering",
    "convergence": "convergence",
    "points": "CoM · DCM · eCMP",
    "push": "push",
    "touchdown": "touchdown",
}


def layer_labels() -> dict[str, str]:
    """Every toggleable layer → its checkbox label."""
    extra = {"robot": "robot", "volume": "3D feasible volume (slower)", **CONE_LAYERS}
    return {**LAYERS, **extra, **SHORT_LABELS}


def layer_hints() -> dict[str, str]:
    """Every toggleable layer → its long description (the checkbox's hint)."""
    hints = dict(LAYERS)
    hints["points"] = "CoM, DCM and eCMP (desired values ringed in black; small: e_nom)"
    hints["touchdown"] = "touchdown targets: planned (dark grey), adjusted by the step strategy"
    return hints


def swatch_html(labels: Mapping[str, str], sw: Mapping[str, Swatch]) -> str:
    """The hidden element the page script reads (label → {c: colours, s: style}); escaped."""
    data = {
        labels[k]: {"c": [colors.hex_color(c) for c in cs], "s": style}
        for k, (cs, style) in sw.items()
        if k in labels
    }
    return f'<div data-ecmp-swatches="{esc(json.dumps(data))}" style="display:none"></div>'


class LegendPanel:
    """The floating legend of one GUI (the server's, or one tab's).

    Args:
        gui: where to add the panel.
        on_layer: called with (layer, visible) when a checkbox changes.

    Attributes:
        layers: layer → its checkbox (every layer, the folded ones included).
        readout: the hover read-out's markdown.
    """

    def __init__(self, gui: viser.GuiApi, on_layer: Callable[[str, bool], None]) -> None:
        labels = layer_labels()
        self.panel = gui.add_panel()
        self.layers: dict[str, viser.GuiCheckboxHandle] = {}
        with self.panel.add_tab("Legend", icon=viser.Icon.LIST):
            gui.add_html(swatch_html(labels, swatches()))
            hints = layer_hints()
            for k in MAIN_LAYERS:
                self.layers[k] = gui.add_checkbox(
                    labels[k], k not in OFF_BY_DEFAULT, hint=hints.get(k)
                )
            self.readout = gui.add_markdown("")
            with gui.add_folder("more layers", expand_by_default=False):
                for k, label in labels.items():
                    if k not in self.layers:
                        self.layers[k] = gui.add_checkbox(label, k not in OFF_BY_DEFAULT)
        self.panel.float(x=10, y=-10, width=230)
        for k, cb in self.layers.items():
            _bind(cb, k, on_layer)

    def show_readout(self, text: str) -> None:
        """Show the hover read-out (markdown, escaped by its maker; '' clears it)."""
        if self.readout.content != text:
            self.readout.content = text

    def remove(self) -> None:
        """Remove the panel."""
        self.panel.remove()


def _bind(cb: viser.GuiCheckboxHandle, layer: str, on_layer: Callable[[str, bool], None]) -> None:
    def changed(_: object) -> None:
        on_layer(layer, bool(cb.value))

    cb.on_update(changed)
