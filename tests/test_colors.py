"""Colours: the sets keep the paper's; no marker shares a set's colour (issue 14)."""

from __future__ import annotations

import colorsys
import itertools

from ecmp_viz import colors


def _hue_deg(rgb: tuple[int, int, int]) -> float:
    h, _, _ = colorsys.rgb_to_hsv(*(c / 255.0 for c in rgb))
    return 360.0 * h


def _distance(a: tuple[int, int, int], b: tuple[int, int, int]) -> float:
    """Euclidean distance in RGB 0-255 (an independent, crude perceptual proxy)."""
    return sum((x - y) ** 2 for x, y in zip(a, b)) ** 0.5


def test_sets_keep_the_papers_hues():
    # SUPPLEMENT.md: CoP blue, friction red, upper orange, lower magenta, feasible black,
    # ankle grey, recovering purple, convergence green. Hue bands in degrees.
    bands = {
        "cop": (200, 250),
        "friction": (-15, 15),
        "torsion_upper": (20, 45),
        "torsion_lower": (290, 330),
        "recovering": (260, 300),
    }
    for name, (lo, hi) in bands.items():
        h = _hue_deg(colors.SET_COLORS[name])
        h = h - 360.0 if h > 345.0 else h
        assert lo <= h <= hi, (name, h)
    assert max(colors.SET_COLORS["feasible"]) < 40
    g = colors.SET_COLORS["ankle"]
    assert max(g) - min(g) < 10 and 90 < g[0] < 200
    assert 100 <= _hue_deg(colors.CONVERGENCE) <= 160


def test_no_marker_shares_a_set_colour():
    sets = {**colors.SET_COLORS, "convergence": colors.CONVERGENCE}
    assert {"com", "dcm", "ecmp"} <= set(colors.POINT_COLORS)
    for (pn, p), (sn, s) in itertools.product(colors.POINT_COLORS.items(), sets.items()):
        assert _distance(p, s) >= 90.0, f"{pn} {p} too close to set {sn} {s}"


def test_the_three_state_points_differ_from_each_other():
    pts = [colors.COM, colors.DCM, colors.ECMP]
    for a, b in itertools.combinations(pts, 2):
        assert _distance(a, b) >= 120.0
