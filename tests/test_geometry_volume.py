"""The stacked-section 3D volume: closed, and exact at the sampled heights."""

from __future__ import annotations

import numpy as np

from ecmp_viz.geometry import polygon as P
from ecmp_viz.geometry.sets import project_kinds
from ecmp_viz.geometry.volume import feasible_volume


def test_volume_is_closed_and_its_sections_match_the_exact_sets(hand_contact):
    zs = (-0.4, 0.3)
    mesh = feasible_volume(hand_contact, e_z_range=zs, levels=5)
    assert mesh is not None and mesh.is_watertight and mesh.volume > 0
    for z in np.linspace(*zs, 5)[1:-1]:
        sec = mesh.section(plane_origin=[0, 0, z], plane_normal=[0, 0, 1])
        pts = np.asarray(sec.vertices)[:, :2]
        exact = project_kinds(hand_contact.replace(e_z=float(z)), None).vertices
        assert P.hausdorff(P.convex_hull(pts), exact) < 1e-6


def test_volume_is_none_when_the_set_is_empty(double_support):
    assert feasible_volume(double_support, e_z_range=(1.0, 1.5), levels=3) is None
