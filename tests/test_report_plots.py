"""The report's matplotlib plots (issue 14): real time axes with units, whole legends,
the viewer's phase colours, commanded vs realised e_z labelled apart, snapshots with the
DCM and the V̇ = 0 line clipped to the panel, log strings still inert."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

from ecmp_viz import colors
from ecmp_viz.analysis import report_plots as rp

SVG = "{http://www.w3.org/2000/svg}"


def _texts(svg: str) -> list[str]:
    root = ET.fromstring(svg)
    return ["".join(e.itertext()) for e in root.iter(f"{SVG}text")]


def _groups(svg: str, prefix: str) -> list[ET.Element]:
    root = ET.fromstring(svg)
    return [g for g in root.iter(f"{SVG}g") if (g.get("id") or "").startswith(prefix)]


def test_line_plot_has_time_ticks_units_and_whole_legend_labels():
    t = np.linspace(0.0, 4.0, 401)
    labels = ("e_z commanded (controller)", "e_z realised (measured wrenches, eq. 58)")
    svg = rp.line_plot("e_z", t, {labels[0]: 1e-18 * t, labels[1]: np.sin(t)}, "m")
    texts = _texts(svg)
    assert "t [s]" in texts and "[m]" in texts
    for lab in labels:
        assert lab in texts  # the whole label, not cut
    ticks = []
    for g in _groups(svg, "xtick_"):
        ticks += ["".join(e.itertext()) for e in g.iter(f"{SVG}text")]
    values = [float(x.replace("−", "-")) for x in ticks]
    assert len(values) >= 5 and min(values) == 0.0 and max(values) == 4.0  # real time ticks
    assert len(_groups(svg, "ytick_")) >= 3


def test_line_plot_legend_lies_inside_the_figure():
    t = np.linspace(0.0, 2.0, 50)
    fig = rp.line_figure("τ_c", t, {"τ_c y realised (measured) with a long name": t}, "N·m")
    assert fig is not None
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    r = canvas.get_renderer()
    box = fig.axes[0].get_legend().get_window_extent(r)
    fb = fig.bbox
    assert box.x0 >= fb.x0 - 1 and box.x1 <= fb.x1 + 1 and box.y0 >= fb.y0 - 1
    assert box.y1 <= fb.y1 + 1


def test_phase_timeline_uses_the_viewers_phase_colours_and_a_time_axis():
    phases = [
        {"phase": "nominal", "t_start": 0.0, "t_end": 0.8},
        {"phase": "ankle_saturated", "t_start": 0.8, "t_end": 1.0},
        {"phase": "hip_height", "t_start": 1.0, "t_end": 2.0},
    ]
    svg = rp.phase_timeline(phases, 3.0)
    for p in phases:
        assert colors.hex_color(colors.PHASE_COLORS[str(p["phase"])]) in svg
        assert p["phase"] in _texts(svg)
    assert "t [s]" in _texts(svg) and len(_groups(svg, "xtick_")) >= 4


def test_report_plots_both_e_z_with_distinct_labels():
    from ecmp_viz.analysis.report import render_report
    from ecmp_viz.analysis.summary import Series

    n = 50
    t_ns = np.arange(n, dtype=np.int64) * 10_000_000
    s = Series(
        t_ns=t_ns,
        com=np.tile([0.0, 0.0, 0.9], (n, 1)),
        com_vel=np.zeros((n, 3)),
        dcm_error=np.zeros(n),
        e_z=np.full(n, 0.01),
        tau_c=np.zeros((n, 3)),
        mass=79.2,
        e_z_cmd=np.zeros(n),
        tau_c_cmd=np.ones((n, 3)),
    )
    page = render_report({"duration_s": 0.5, "phases": []}, s, [], "log.mcap")
    for lab in (
        "e_z commanded (controller)",
        "e_z realised (measured wrenches, eq. 58)",
        "τ_c y commanded",
        "τ_c y realised (measured)",
    ):
        assert lab in page
    s2 = Series(
        t_ns=t_ns,
        com=s.com,
        com_vel=s.com_vel,
        dcm_error=s.dcm_error,
        e_z=s.e_z,
        tau_c=s.tau_c,
        mass=79.2,
    )
    page2 = render_report({"duration_s": 0.5, "phases": []}, s2, [], "log.mcap")
    assert "e_z realised (measured wrenches, eq. 58)" in page2 and "e_z commanded" not in page2


def test_snapshot_has_the_dcm_and_the_convergence_line_clipped_to_the_panel():
    square = np.array([[0.1, 0.1], [-0.1, 0.1], [-0.1, -0.1], [0.1, -0.1]])
    svg = rp.sets_snapshot(
        {
            "feasible": square,
            "ankle": 0.9 * square,
            "recovering": square * [0.5, 1.0] + [0.05, 0],
            "cop": 40 * square,
        },
        {"com": np.zeros(2), "dcm": np.array([0.03, 0.0]), "e_real": None, "probe": None},
        (np.array([0.02, 0.0]), np.array([1.0, 0.0])),
        "t = 1.00 s",
    )
    texts = _texts(svg)
    assert "DCM ξ" in texts and "V̇ = 0 (eq. 57)" in texts and "x [m]" in texts
    green = colors.hex_color(colors.CONVERGENCE)
    root = ET.fromstring(svg)
    # the legend's handles and the markers' definitions are not data lines
    legend = {
        id(p)
        for g in root.iter(f"{SVG}g")
        if (g.get("id") or "").startswith("legend")
        for p in g.iter(f"{SVG}path")
    }
    legend |= {id(p) for d in root.iter(f"{SVG}defs") for p in d.iter(f"{SVG}path")}
    data = [p for p in root.iter(f"{SVG}path") if id(p) not in legend]
    green_lines = [p for p in data if f"stroke: {green}" in (p.get("style") or "")]
    assert len(green_lines) == 1 and green_lines[0].get("clip-path")
    blue = colors.hex_color(colors.SET_COLORS["cop"])  # a set 40× larger than the view
    cop = [p for p in data if f"stroke: {blue}" in (p.get("style") or "")]
    assert len(cop) == 1 and cop[0].get("clip-path")


@pytest.mark.parametrize("hostile", ["<img src=x onerror=alert(1)>", "$\\frac{1}{0}$ </svg>"])
def test_log_strings_in_plots_stay_text(hostile):
    from tests.test_escaping import _assert_inert

    t = np.linspace(0, 1, 10)
    _assert_inert(rp.line_plot(hostile, t, {hostile: t}, "m"), hostile)
    _assert_inert(rp.phase_timeline([{"phase": hostile, "t_start": 0, "t_end": 1}], 1.0), hostile)
    sq = np.array([[0.1, 0.1], [-0.1, 0.1], [-0.1, -0.1], [0.1, -0.1]])
    _assert_inert(rp.sets_snapshot({"feasible": sq}, {}, None, hostile), hostile)
