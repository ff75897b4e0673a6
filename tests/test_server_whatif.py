"""Pure (no browser) tests of the viewer's what-if overrides, numbers and drawing shapes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ecmp_viz.analysis.limiting import limiting_constraint

from ecmp_viz.geometry.sets import compute_sets
from server import shapes
from server.app import bundled_scenarios
from server.whatif import Overrides, apply_overrides, frame_mu, nominal_ecmp, summarize


@pytest.fixture(scope="module")
def scenarios():
    return bundled_scenarios()


def test_bundled_scenarios_are_all_listed(scenarios):
    assert {"double_support", "single_support", "uneven_terrain", "roller_board"} <= set(scenarios)
    assert "multi_contact" in scenarios


def test_overrides_replace_only_what_is_given(scenarios):
    f = scenarios["multi_contact"].frame
    g = apply_overrides(f, Overrides(mu=0.9))
    assert g.e_z == f.e_z and np.array_equal(g.tau_c, f.tau_c)
    mus = [c.mu for c in g.contacts]
    assert mus[:2] == [0.9, 0.9]
    assert mus[2] is None  # the force-closure hand stays force closure
    h = apply_overrides(f, Overrides(e_z=-0.2, tau_c=(1.0, 2.0, 3.0)))
    assert h.e_z == -0.2 and h.tau_c.tolist() == [1.0, 2.0, 3.0]
    assert frame_mu(h) == 0.4
    assert apply_overrides(f, Overrides()) is f


@pytest.mark.parametrize("e_z", [0.2, 0.0, -0.46])
def test_single_support_friction_square_follows_eq_53(scenarios, e_z):
    s = scenarios["single_support"]
    f = apply_overrides(s.frame, Overrides(e_z=e_z))
    v = compute_sets(f, constraints=s.constraints).polygons["friction"]
    edge = 2.0 * 0.4 / math.sqrt(2.0) * (f.com[2] - e_z)
    assert np.ptp(v[:, 0]) == pytest.approx(edge, abs=1e-6)
    assert np.ptp(v[:, 1]) == pytest.approx(edge, abs=1e-6)


def test_summary_names_the_constraint_that_excludes_e_nom(scenarios):
    s = scenarios["roller_board"]
    sets = compute_sets(s.frame, constraints=s.constraints)
    summ = summarize(s.frame, sets, s.k_nom)
    e_nom = nominal_ecmp(s.frame, s.k_nom)
    b = s.frame.b
    assert e_nom[0] == pytest.approx(0.1 * (1 + b * 4.0))
    assert summ.reference_name == "e_nom"
    assert summ.excluded and summ.distances["feasible"] > 0
    # the one definition (ecmp_viz.analysis.limiting): the family at the nearest feasible point
    lim = limiting_constraint(s.frame, summ.reference, constraints=s.constraints)
    assert (summ.limiting, summ.limiting_contact) == (lim.constraint, lim.contact)
    # along +x (e_nom's direction) the feasible set ends at the CoP bound x = 0.05 m, inside
    # the friction square's μ~ Δz = 0.057 m: the CoP rows of both feet are the active ones
    assert summ.limiting == "cop" and lim.nearest_xy[0] == pytest.approx(0.05, abs=1e-9)
    assert summ.recovering_empty is True
    single = scenarios["single_support"]
    summ1 = summarize(single.frame, compute_sets(single.frame), single.k_nom)
    assert summ1.reference_name == "CoM" and summ1.recovering_empty is None
    assert not summ1.excluded


def test_clip_to_square_hides_clip_edges():
    big = np.array([[-10.0, -10.0], [10.0, -10.0], [10.0, 10.0], [-10.0, 10.0]])
    c = shapes.clip_to_square(big, np.zeros(2), 0.5)
    assert len(c.vertices) == 4 and not c.drawn.any()
    half = np.array([[0.0, -10.0], [10.0, -10.0], [10.0, 10.0], [0.0, 10.0]])
    c = shapes.clip_to_square(half, np.zeros(2), 0.5)
    assert c.drawn.sum() == 1  # only the edge x = 0 is a real boundary
    segs = shapes.loop_segments(c.vertices, 0.3, c.drawn)
    assert segs.shape == (1, 2, 3) and np.allclose(segs[0, :, 0], 0.0)
    assert np.allclose(segs[..., 2], 0.3)


def test_fan_and_quaternion():
    sq = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    v, f = shapes.fan_mesh(sq, 0.1)
    assert v.shape == (4, 3) and f.shape == (2, 3)
    assert shapes.fan_mesh(sq[:2], 0.0)[1].shape == (0, 3)
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        w, x, y, z = q
        R = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )
        got = shapes.rotation_to_wxyz(R)
        assert np.allclose(got, q if q[0] >= 0 else -q, atol=1e-9)
