"""The shadow-vertex projection agrees with the HiGHS support-LP expansion.

Both compute the same polygon by independent algorithms (a parametric dense
simplex vs. iterative support-point expansion with HiGHS); they must agree to a
Hausdorff distance below 1e-8 m, on emptiness and on the unbounded flag, on
random frames of every support kind, infeasible frames and degenerate ones.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from ecmp_viz.geometry import polygon as poly
from ecmp_viz.geometry.constraints import KINDS
from ecmp_viz.geometry.contacts import PointContact, SurfaceContact
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.geometry.projection import project
from ecmp_viz.geometry.section import Section
from ecmp_viz.geometry.shadow import FastProjectedPolygon, project_auto, project_fast
from ecmp_viz.geometry.wrench import build_wrench_polyhedron
from ecmp_viz.spatial import rotation_from_rpy

#: Hausdorff tolerance between the two methods [m].
HAUSDORFF_TOL = 1e-8
SUPPORTS = ("single", "double_flat", "double_tilted", "double_noncoplanar")
#: The five polygons of compute_sets plus a two-kind subset.
KIND_SETS = [(k,) for k in KINDS] + [KINDS, ("cop", "friction")]
ALL_SUBSETS = [c for r in range(5) for c in itertools.combinations(KINDS, r)]


def hand(normal: np.ndarray | None = None) -> PointContact:
    """The hand contact of the brief: force closure, -5 <= f_n <= 35 N."""
    if normal is None:
        normal = np.array([0.0, 1.0, 0.0])
    return PointContact("hand", [0.3, -0.6, 1.1], normal, f_n_min=-5.0, f_n_max=35.0, mu=None)


def random_frame(rng: np.random.Generator, support: str, with_hand: bool) -> Frame:
    """A random frame: feet ~ ±0.1 m apart, rotations up to ~20°, |τ_c| <= 30 N·m.

    Args:
        support: one of :data:`SUPPORTS`.
        with_hand: add the point contact of :func:`hand`.
    """
    deg = np.pi / 180.0
    feet = []
    n_feet = 1 if support == "single" else 2
    for i in range(n_feet):
        side = 1.0 if i == 0 else -1.0
        pos = np.array([rng.uniform(-0.1, 0.1), side * rng.uniform(0.07, 0.15), 0.0])
        if support in ("single", "double_flat"):
            R = rotation_from_rpy(0.0, 0.0, rng.uniform(-20, 20) * deg)
        else:
            R = rotation_from_rpy(*(rng.uniform(-20, 20, 3) * deg))
        if support == "double_noncoplanar":
            pos[2] = rng.uniform(-0.15, 0.15)
        feet.append(
            SurfaceContact(
                f"foot{i}",
                pos,
                R,
                half_length_x=rng.uniform(0.07, 0.12),
                half_length_y=rng.uniform(0.035, 0.06),
                mu=rng.uniform(0.3, 1.0),
                f_min=float(rng.choice([0.0, rng.uniform(0.0, 30.0)])),
            )
        )
    contacts = list(feet)
    if with_hand:
        nrm = np.array([0.0, 1.0, 0.0]) + rng.uniform(-0.3, 0.3, 3)
        contacts.append(hand(nrm))
    com = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.08, 0.08), rng.uniform(0.8, 1.0)])
    return Frame.from_delta_z(
        mass=rng.uniform(60.0, 90.0),
        com=com,
        delta_z=rng.uniform(0.7, 1.0),
        e_z=rng.uniform(-0.5, 0.3),
        tau_c=rng.uniform(-30.0, 30.0, 3),
        contacts=tuple(contacts),
    )


def stress_frames(seed: int, n: int):
    """Frames of every support kind, some with huge τ_c or e_z, with 5 kind sets each.

    Yields (index, frame, kind sets); the sequence only depends on ``seed``.
    """
    rng = np.random.default_rng(seed)
    for i in range(n):
        frame = random_frame(rng, SUPPORTS[i % 4], bool((i // 4) % 2))
        if i % 7 == 0:
            frame = frame.replace(tau_c=rng.uniform(-100.0, 100.0, 3))
        if i % 11 == 0:
            frame = frame.replace(e_z=float(rng.uniform(-1.5, 1.2)))
        picks = rng.choice(len(ALL_SUBSETS), 4, replace=False)
        yield i, frame, [ALL_SUBSETS[j] for j in picks] + [KINDS]


def both(frame: Frame, kinds: tuple[str, ...]):
    P = build_wrench_polyhedron(frame, kinds)
    S = P.section(frame.com[:2])
    return project_fast(S), project(S)


def assert_agree(frame: Frame, kinds: tuple[str, ...]) -> FastProjectedPolygon:
    fast, ref = both(frame, kinds)
    assert fast.is_empty == ref.is_empty, (kinds, fast.vertices, ref.vertices)
    if not ref.is_empty:
        hd = poly.hausdorff(fast.vertices, ref.vertices)
        assert hd < HAUSDORFF_TOL, (kinds, hd, fast.vertices, ref.vertices)
        assert fast.unbounded == ref.unbounded, kinds
    return fast


@pytest.mark.parametrize("with_hand", [False, True])
@pytest.mark.parametrize("support", SUPPORTS)
def test_random_frames_agree(support: str, with_hand: bool) -> None:
    rng = np.random.default_rng(1000 + 10 * SUPPORTS.index(support) + with_hand)
    n_nonempty = 0
    for _ in range(12):
        frame = random_frame(rng, support, with_hand)
        for kinds in KIND_SETS:
            fast = assert_agree(frame, kinds)
            n_nonempty += not fast.is_empty
    assert n_nonempty > 20  # the test exercised real polygons, not only empty sets


def test_every_subset_of_kinds() -> None:
    rng = np.random.default_rng(7)
    for support, with_hand in [("double_noncoplanar", False), ("double_tilted", True)]:
        for _ in range(3):
            frame = random_frame(rng, support, with_hand)
            for kinds in ALL_SUBSETS:
                assert_agree(frame, kinds)


def test_infeasible_frames_are_empty() -> None:
    rng = np.random.default_rng(11)
    for support in SUPPORTS:
        frame = random_frame(rng, support, False)
        above = frame.replace(e_z=float(frame.com[2]) + 0.2)  # needs a downward Σf_z
        heavy = frame.replace(
            contacts=tuple(
                SurfaceContact(
                    c.name,
                    c.position,
                    c.R_world_contact,
                    c.half_length_x,
                    c.half_length_y,
                    c.mu,
                    f_min=5000.0,
                )
                for c in frame.contacts
            )
        )
        for f in (above, heavy):
            for kinds in KIND_SETS:
                fast = assert_agree(f, kinds)
                # Flat feet cannot push down or hold 5 kN each (tilted ones can, with
                # tangential forces that only the friction cone limits).
                if support in ("single", "double_flat"):
                    assert fast.is_empty, (support, kinds)


def flat_foot(name: str, y: float, mu: float = 0.6, rpy=(0.0, 0.0, 0.0)) -> SurfaceContact:
    return SurfaceContact(name, [0.0, y, 0.0], rotation_from_rpy(*rpy), 0.1, 0.05, mu)


def test_degenerate_point_when_e_z_is_at_com_height() -> None:
    # Σ f_z = 0 with f_z >= 0: every force vanishes, e = com_xy (τ_c = 0).
    frame = Frame.from_delta_z(
        mass=70.0,
        com=[0.02, -0.01, 0.9],
        delta_z=0.9,
        e_z=0.9,
        tau_c=[0, 0, 0],
        contacts=(flat_foot("l", 0.1), flat_foot("r", -0.1)),
    )
    for kinds in [("friction",), KINDS]:
        fast = assert_agree(frame, kinds)
        assert len(fast.vertices) == 1
        np.testing.assert_allclose(fast.vertices[0], [0.02, -0.01], atol=1e-9)
    assert_agree(frame, ("cop",))  # f_xy are free there: unbounded, clipped to the box


def test_degenerate_segment_frictionless_tilted_feet() -> None:
    # μ = 0: each force is along its normal; one free parameter → a segment.
    frame = Frame.from_delta_z(
        mass=70.0,
        com=[0.0, 0.0, 0.9],
        delta_z=0.9,
        e_z=0.0,
        tau_c=[0, 0, 0],
        contacts=(
            flat_foot("l", 0.1, mu=0.0, rpy=(0.2, 0.0, 0.0)),
            flat_foot("r", -0.1, mu=0.0, rpy=(-0.1, 0.0, 0.0)),
        ),
    )
    fast = assert_agree(frame, ("friction",))
    assert len(fast.vertices) == 2
    single = frame.replace(contacts=frame.contacts[:1])
    fast = assert_agree(single, ("friction",))
    assert len(fast.vertices) == 1


def test_no_equalities_and_box_only() -> None:
    # Without equalities or rows the set is the whole box.
    E = np.eye(2)
    r = project_fast(
        Section(
            np.zeros((0, 2)),
            np.zeros(0),
            np.zeros((0, 2)),
            np.zeros(0),
            E,
            np.zeros(2),
            np.zeros(2),
            box=1.0,
        )
    )
    assert r.unbounded
    assert poly.hausdorff(r.vertices, np.array([[1, 1], [-1, 1], [-1, -1], [1, -1.0]])) < 1e-12


def test_inconsistent_equalities_are_empty() -> None:
    C = np.array([[1.0, 0.0], [1.0, 0.0]])
    d = np.array([1.0, 2.0])
    r = project_fast(
        Section(np.zeros((0, 2)), np.zeros(0), C, d, np.eye(2), np.zeros(2), np.zeros(2))
    )
    assert r.is_empty


def test_project_auto_uses_fast_path() -> None:
    rng = np.random.default_rng(3)
    frame = random_frame(rng, "double_tilted", True)
    P = build_wrench_polyhedron(frame, KINDS)
    r = project_auto(P.section(frame.com[:2]))
    assert r.method == "shadow" and not r.fell_back


@pytest.mark.parametrize(
    "seed, index, kinds",
    [
        (1, 242, ("cop", "torsion_upper")),  # a noise-level pivot once corrupted the tableau
        (2, 298, ("cop",)),  # a lineality space that a Cholesky rank test missed
    ],
)
def test_regressions_from_stress_runs(seed: int, index: int, kinds: tuple[str, ...]) -> None:
    for i, frame, _ in stress_frames(seed, index + 1):
        if i == index:
            assert not assert_agree(frame, kinds).is_empty


def test_no_variables() -> None:
    z = np.zeros
    e0 = np.array([0.1, 0.2])
    r = project_fast(Section(z((0, 0)), z(0), z((4, 0)), z(4), z((2, 0)), e0, z(2)))
    np.testing.assert_array_equal(r.vertices, [e0])
    assert project_fast(
        Section(z((0, 0)), z(0), z((4, 0)), np.ones(4), z((2, 0)), e0, z(2))
    ).is_empty


def test_project_auto_falls_back_on_internal_failure(monkeypatch: pytest.MonkeyPatch) -> None:
    from ecmp_viz.geometry import shadow

    def broken(*args, **kwargs):
        raise shadow.ShadowVertexError("injected")

    frame = Frame.from_delta_z(
        mass=70.0,
        com=[0.0, 0.0, 0.9],
        delta_z=0.9,
        e_z=0.0,
        tau_c=[0, 0, 0],
        contacts=(flat_foot("l", 0.1), flat_foot("r", -0.1)),
    )
    P = build_wrench_polyhedron(frame, KINDS)
    S = P.section(frame.com[:2])
    assert len(project_auto(S).vertices) >= 3
    monkeypatch.setattr(shadow, "_rotate", broken)
    r = project_auto(S)
    assert r.fell_back and r.method == "reference" and "injected" in r.fallback_reason
    assert r.lp_count > 0
    assert poly.hausdorff(r.vertices, project(S).vertices) == 0.0


def _agree_generic(A, b, C, d, E, e0) -> bool:
    S = Section(A, b, C, d, E, e0, np.zeros(2))
    fast, ref = project_fast(S), project(S)
    assert fast.is_empty == ref.is_empty
    if not ref.is_empty:
        assert poly.hausdorff(fast.vertices, ref.vertices) < HAUSDORFF_TOL
        assert fast.unbounded == ref.unbounded
    return not ref.is_empty


def test_generic_random_polyhedra() -> None:
    # Not from contact frames: random (often unbounded or empty) polyhedra, integer
    # data on every third case (parallel rows, dual degeneracy), maps of any scale.
    rng = np.random.default_rng(0)
    nonempty = 0
    for t in range(150):
        n = int(rng.integers(2, 9))
        m = int(rng.integers(0, 25))
        q = min(int(rng.integers(0, 3)), n - 1)
        A = rng.normal(size=(m, n))
        if t % 3 == 0:
            A = np.round(A)
        b = rng.uniform(-0.5, 2.0, m)
        C, d = rng.normal(size=(q, n)), 0.3 * rng.normal(size=q)
        E = rng.normal(size=(2, n)) * rng.choice([1e-3, 1.0, 10.0])
        nonempty += _agree_generic(A, b, C, d, E, rng.normal(size=2))
    assert nonempty > 60


@pytest.mark.parametrize("n", [3, 5, 7])
def test_primal_degenerate_cross_polytope_and_cube(n: int) -> None:
    # |x|_1 <= 1 has 2^(n-1) active rows at each vertex (Bland's rule must not cycle).
    rng = np.random.default_rng(n)
    signs = np.array(list(itertools.product([-1.0, 1.0], repeat=n)))
    none = (np.zeros((0, n)), np.zeros(0))
    for A, b in [
        (signs, np.ones(len(signs))),
        (np.vstack([np.eye(n), -np.eye(n)]), np.ones(2 * n)),
    ]:
        for E in (rng.integers(-2, 3, size=(2, n)).astype(float), rng.normal(size=(2, n))):
            assert _agree_generic(A, b, *none, E, np.zeros(2))
