"""The one argument of the exact projections (ecmp_viz/geometry/section.py).

Checked against the definitions, not against the code's own output: the scaled rows
say ``A w <= b`` and ``|e0 + E w - center|_inf <= box`` for random w; a change of
variables ``w = D v`` leaves the projected set unchanged (computed by the reference
expansion, to its 1e-9 m tolerance); the clip-box flag is the distance to the box.
"""

from __future__ import annotations

import numpy as np
from test_geometry_shadow import SUPPORTS, random_frame

from ecmp_viz.geometry import polygon as poly
from ecmp_viz.geometry.projection import project
from ecmp_viz.geometry.section import Section
from ecmp_viz.geometry.wrench import build_wrench_polyhedron


def _random_section(rng: np.random.Generator, box: float = 10.0) -> Section:
    n = 7
    return Section(
        rng.normal(size=(12, n)),
        rng.uniform(0.1, 1.0, 12),
        rng.normal(size=(2, n)),
        rng.normal(size=2),
        rng.normal(size=(2, n)) * 3.0,
        rng.normal(size=2),
        rng.normal(size=2),
        box,
    )


def test_float_arrays_are_kept_and_others_converted() -> None:
    rng = np.random.default_rng(0)
    s = _random_section(rng)
    again = Section(s.A, s.b, s.C, s.d, s.E, s.e0, s.center, 3)
    # the coherent projector reuses its elimination while C and d are the same objects
    assert again.C is s.C and again.d is s.d and again.A is s.A
    assert type(again.box) is float and again.box == 3.0
    ints = Section([[1, 0]], [2], [[0, 1]], [1], [[1, 0], [0, 1]], [0, 0], [0, 0])
    assert all(a.dtype == np.float64 for a in (ints.A, ints.b, ints.C, ints.E, ints.center))


def test_scaled_rows_are_the_inequalities_and_the_clip_box() -> None:
    rng = np.random.default_rng(1)
    for _ in range(20):
        s = _random_section(rng, box=float(rng.uniform(0.5, 5.0)))
        scale, G, h = s.scaled_inequalities()
        assert scale == 1.0 / np.abs(s.E).max()
        for w in rng.normal(size=(200, s.A.shape[1])):
            e = s.e0 + s.E @ w
            inside = bool(np.all(s.A @ w <= s.b) and np.abs(e - s.center).max() <= s.box)
            assert bool(np.all(G @ (w / scale) <= h + 1e-12)) == inside
            np.testing.assert_allclose(s.image(w), e, rtol=0, atol=1e-12)


def test_a_change_of_variables_leaves_the_set_unchanged() -> None:
    rng = np.random.default_rng(2)
    for i in range(6):
        frame = random_frame(rng, SUPPORTS[i % 4], bool(i % 2))
        s = build_wrench_polyhedron(frame).section(frame.com[:2])
        D = rng.uniform(0.2, 5.0, s.A.shape[1])
        v = s.columns_scaled(D)
        np.testing.assert_array_equal(v.A, s.A * D)
        a, b = project(s), project(v)
        assert a.is_empty == b.is_empty
        if not a.is_empty:
            assert poly.hausdorff(a.vertices, b.vertices) < 1e-6
            assert a.unbounded == b.unbounded


def test_unbounded_is_reaching_the_clip_box() -> None:
    s = Section(np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2)), np.zeros(0), np.eye(2),
                np.zeros(2), np.array([1.0, 2.0]), 0.5)  # fmt: skip
    assert s.unbounded(np.array([[1.5, 2.0], [1.0, 2.2]]))
    assert not s.unbounded(np.array([[1.4, 2.0], [1.0, 2.2]]))
    assert not s.unbounded(np.zeros((0, 2)))
    assert project(s).unbounded
