"""The set engine on hard frames: shadow vs reference vs an independent LP (issue 12).

Hypothesis draws unbounded, clipped, degenerate (μ = 0 on one contact, coincident
contacts, f_min near the load, tiny contacts), near-coplanar and badly scaled
frames. On each, every polygon of ``compute_sets`` (default path) must

- agree with :class:`independent_lp.IndependentSetLP` (scipy ``linprog`` over the
  raw local contact wrenches, rows written from eqs. 2-9 in the test) to
  ``LP_TOL``: same emptiness, vertices inside, equal support values in 12
  directions and every edge normal;
- agree with the reference HiGHS expansion to ``HAUSDORFF_TOL`` whenever the
  reference answers;
- never be "unknown" and never raise.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from independent_lp import IndependentSetLP, check_polygon

from ecmp_viz.errors import SolverError
from ecmp_viz.geometry import polygon as poly
from ecmp_viz.geometry.constraints import KINDS
from ecmp_viz.geometry.contacts import PointContact, SurfaceContact
from ecmp_viz.geometry.coplanar import CoplanarTolerance, snap_coplanar
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.geometry.sets import compute_sets
from ecmp_viz.spatial import rotation_from_rpy

#: Independent LP vs our polygons [m] (HiGHS at 1e-10 on metre-scaled variables).
LP_TOL = 1e-6
#: Shadow (default path) vs the reference expansion [m].
HAUSDORFF_TOL = 1e-7
CASES = (
    "unbounded",
    "clipped",
    "mu0",
    "coincident",
    "fmin_load",
    "tiny",
    "near_coplanar",
    "badly_scaled",
)
SETTINGS = settings(
    max_examples=6,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)

unit = st.floats(0.0, 1.0)


def _u(draw, lo: float, hi: float) -> float:
    return lo + (hi - lo) * draw(unit)


@st.composite
def hard_frames(draw, case: str):
    """(frame, box [m]) of one of :data:`CASES`."""
    deg = math.pi / 180.0
    mass = _u(draw, 50.0, 100.0)
    dz = _u(draw, 0.7, 1.0)
    hx, hy = _u(draw, 0.06, 0.12), _u(draw, 0.03, 0.07)
    mu = [_u(draw, 0.2, 1.0), _u(draw, 0.2, 1.0)]
    pos = [
        np.array([_u(draw, -0.1, 0.1), _u(draw, 0.07, 0.15), 0.0]),
        np.array([_u(draw, -0.1, 0.1), -_u(draw, 0.07, 0.15), 0.0]),
    ]
    rpy = [(0.0, 0.0, _u(draw, -0.3, 0.3)), (0.0, 0.0, _u(draw, -0.3, 0.3))]
    f_min = [0.0, 0.0]
    com = np.array([_u(draw, -0.05, 0.05), _u(draw, -0.05, 0.05), _u(draw, 0.8, 1.0)])
    e_z = _u(draw, -0.3, 0.1)
    tau_c = np.array([_u(draw, -20, 20) for _ in range(3)])
    box = 10.0
    extra: list = []
    if case == "unbounded":  # non-coplanar feet: the CoP-only (and torsion) sets are open
        pos[0][2] = _u(draw, 0.02, 0.15)
        rpy = [tuple(_u(draw, -20, 20) * deg for _ in range(3)) for _ in range(2)]
    elif case == "clipped":  # a box smaller than the sets
        box = _u(draw, 0.01, 0.2)
    elif case == "mu0":
        mu[int(draw(st.integers(0, 1)))] = 0.0
        rpy[0] = (_u(draw, -0.2, 0.2), _u(draw, -0.2, 0.2), 0.0)
    elif case == "coincident":
        pos[1] = pos[0].copy()
        rpy[1] = rpy[0]
    elif case == "fmin_load":
        load = mass / (dz / 9.81) * (com[2] - e_z)  # Σ f_z = (m/b²)(x_z − e_z)
        f_min = [0.5 * load * _u(draw, 0.9, 1.0)] * 2
    elif case == "tiny":
        hx, hy = _u(draw, 1e-4, 2e-3), _u(draw, 1e-4, 2e-3)
    elif case == "near_coplanar":  # the Talos noise: µm heights, 0.1° tilts
        pos[0][2] = _u(draw, -1e-6, 1e-6)
        rpy = [(_u(draw, -0.1, 0.1) * deg, _u(draw, -0.1, 0.1) * deg, r[2]) for r in rpy]
    elif case == "badly_scaled":
        mass = 10.0 ** _u(draw, 0.0, 3.3)  # 1 kg .. 2 t
        shift = np.array([_u(draw, -1e3, 1e3), _u(draw, -1e3, 1e3), 0.0])
        pos = [p + shift for p in pos]
        com = com + shift
        tau_c = tau_c * mass / 10.0
        extra = [PointContact("hand", com + [0.3, -0.5, 0.2], [-1.0, 0.2, 0.0], -5.0, 35.0)]
    feet = [
        SurfaceContact(f"foot{i}", pos[i], rotation_from_rpy(*rpy[i]), hx, hy, mu[i], f_min[i])
        for i in range(2)
    ]
    frame = Frame.from_delta_z(mass, com, dz, e_z=e_z, tau_c=tau_c, contacts=tuple(feet + extra))
    return frame, box


def _check_frame(frame: Frame, box: float, with_reference: bool = True) -> dict[str, int]:
    sets = compute_sets(frame, box=box)
    assert not sets.unknown, sets.fallbacks
    snapped, _ = snap_coplanar(frame)
    kind_sets = {k: (k,) for k in KINDS} | {"feasible": KINDS}
    ref = None
    if with_reference:
        try:
            ref = compute_sets(frame, box=box, backend="reference")
        except SolverError:  # the bare reference may fail where the default path may not
            pass
    counts = {"nonempty": 0, "unbounded": 0}
    for name, kinds in kind_sets.items():
        verts = sets.polygons[name]
        assert verts is not None
        check_polygon(IndependentSetLP(snapped, kinds, box=box), verts, LP_TOL)
        if ref is not None:
            r = ref.polygons[name]
            assert (len(r) == 0) == (len(verts) == 0), name
            if len(r):
                hd = poly.hausdorff(verts, r)
                assert hd <= HAUSDORFF_TOL * max(1.0, box), (name, hd)
        counts["nonempty"] += len(verts) > 0
        counts["unbounded"] += sets.unbounded[name]
    return counts


@pytest.mark.parametrize("case", CASES)
def test_hard_frames_agree_with_an_independent_lp(case: str) -> None:
    seen = {"nonempty": 0, "unbounded": 0}

    @SETTINGS
    @given(hard_frames(case))
    def run(fb) -> None:
        for k, v in _check_frame(*fb).items():
            seen[k] += v

    run()
    assert seen["nonempty"] > 0  # real polygons were compared, not only empty sets
    if case in ("unbounded", "clipped"):
        assert seen["unbounded"] > 0  # and the box clipped some of them


def test_near_coplanar_frames_are_snapped_and_bounded() -> None:
    @SETTINGS
    @given(hard_frames("near_coplanar"))
    def run(fb) -> None:
        frame, _ = fb
        sets = compute_sets(frame, constraints=["cop"])
        assert sets.snapped and sets.to_json()["snapped"] is True
        assert not sets.unbounded["cop"]  # coplanar feet: the CoP set is bounded
        raw = compute_sets(frame, constraints=["cop"], coplanar=None)
        assert not raw.snapped and raw.to_json()["snapped"] is False

    run()


def test_reference_keeps_every_clip_box_corner() -> None:
    # Found by the clipped case above: the reference expansion's hull (tolerance
    # 1e-18) popped the corner (-0.04 - 2e-17, -0.04) of a 1 cm clip box for good.
    R = rotation_from_rpy(0.0, 0.0, -0.3)
    feet = tuple(
        SurfaceContact(f"foot{i}", [-0.1, y, 0.0], R, 0.06, 0.03, 0.2)
        for i, y in enumerate((0.07, -0.07))
    )
    frame = Frame(
        mass=50.0,
        com=[-0.05, -0.05, 0.8],
        b=0.281071199819533,
        e_z=-0.3,
        tau_c=[-20.0, 20.0, -20.0],
        contacts=feet,
    )
    lp = IndependentSetLP(frame, ("cop",), box=0.01)
    check_polygon(lp, compute_sets(frame, box=0.01).polygons["cop"], LP_TOL)  # default: right
    ref = compute_sets(frame, box=0.01, backend="reference").polygons["cop"]
    check_polygon(lp, ref, LP_TOL)
    assert len(ref) == 4


@pytest.mark.parametrize(
    "dz, tilt_deg, snapped",
    [(0.5e-3, 0.5, True), (0.99e-3, 0.0, True), (2.5e-3, 0.0, False), (0.0, 1.5, False)],
)
def test_snapping_tolerances(dz: float, tilt_deg: float, snapped: bool) -> None:
    # 1 mm from the common mean plane and 1° between the normals (the defaults).
    feet = (
        SurfaceContact(
            "l", [0.0, 0.1, dz], rotation_from_rpy(tilt_deg * math.pi / 180, 0, 0), 0.1, 0.05, 0.5
        ),
        SurfaceContact("r", [0.0, -0.1, 0.0], np.eye(3), 0.1, 0.05, 0.5),
    )
    frame = Frame.from_delta_z(70.0, [0.0, 0.0, 0.9], 0.9, e_z=0.0, tau_c=[0, 0, 0], contacts=feet)
    out, moved = snap_coplanar(frame)
    assert moved == snapped
    if snapped:
        a, b = out.contacts
        assert np.array_equal(a.normal, b.normal)
        assert abs(a.normal @ (a.position - b.position)) < 1e-15
        for old, new in zip(feet, out.contacts):
            assert np.linalg.norm(new.position - old.position) <= dz / 2 + 1e-12
            ang = math.degrees(math.acos(min(1.0, float(old.normal @ new.normal))))
            assert ang <= tilt_deg / 2 + 1e-9
    # Tighter tolerances (0.1°, 0.1 mm; a parameter) snap none of these.
    assert not snap_coplanar(frame, CoplanarTolerance(0.1, 1e-4))[1]
