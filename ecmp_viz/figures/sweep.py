"""Fig. 18: Simulation #1, the maximum recoverable push per direction (polar plot)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ecmp_viz.errors import EcmpVizError
from ecmp_viz.figures import common as cm

#: Line colours of the four strategy variants.
VARIANT_COLORS = {
    "ankle": "#1f77b4",
    "ankle+step": "#2ca02c",
    "ankle+hhv": "#ff7f0e",
    "all": "#7b2fbf",
}


class SweepFileError(EcmpVizError, ValueError):
    """The sweep result is missing a field (names the file and the field)."""


def read_sweep(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray, float]]:
    """variant → (directions [deg], max impulse [N·s], mean [N·s]) of push_sweep.json."""
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
        out = {}
        for name, v in doc["variants"].items():
            out[str(name)] = (
                np.asarray(v["directions_deg"], float),
                np.asarray(v["max_impulse_Ns"], float),
                float(v["mean_Ns"]),
            )
    except OSError as exc:
        raise SweepFileError(f"{path}: cannot read ({exc.strerror})") from None
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise SweepFileError(f"{path}: variants: {type(exc).__name__} {exc}") from None
    return out


def fig18(sweep_json: Path) -> tuple[Figure, str]:
    """Polar plot of the maximum recoverable impulse per push direction and variant."""
    data = read_sweep(sweep_json)
    paper = (
        json.loads(Path(sweep_json).read_text(encoding="utf-8"))
        .get("settings", {})
        .get("paper_means_Ns", {})
    )
    fig = cm.new_figure(7.5, 5.6)
    ax = fig.add_subplot(1, 1, 1, projection="polar")
    for name, (d, imp, mean) in data.items():
        th = np.deg2rad(np.r_[d, d[:1]])
        ax.plot(
            th,
            np.r_[imp, imp[:1]],
            color=VARIANT_COLORS.get(name),
            lw=1.5,
            label=f"{name}: mean {mean:.1f} N·s (paper {paper.get(name, float('nan')):.1f})",
        )
    ax.set_title("max recoverable impulse [N·s] per push direction [°]", fontsize=9)
    cm.legend(ax, loc="upper left", bbox_to_anchor=(1.08, 1.0))
    return fig, (
        "Reproduces fig. 18 from benchmarks/results/push_sweep.json: walking in place "
        "(T_SS 0.7 s, T_DS 0.2 s), 0.1 s half-sine pushes at the pelvis 0.25 s into swing, "
        "24 directions, bisection to 0.5 N·s. Differs: our TORO-like model in MuJoCo; "
        "recovery criterion DCM error < 2 cm at the end, no fall."
    )
