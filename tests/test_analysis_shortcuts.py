"""The per-frame shortcuts of issue 17.1 (third round) give the results they replace.

Each one is compared with an independent computation of the same thing: the support
LP's model passed as arrays vs the ``HighsLp`` it replaces (the interior point's
solution bit for bit) and vs scipy's simplex (the optimal value); the reduction of a
frame's sections sharing their d-independent half vs a fresh reduction (bit for
bit); the cached local rows of a sole vs the rows written out; the convex hull's
sort vs ``np.unique`` and scipy's Qhull; ``Frame.replace`` vs building the frame; one
BLAS thread vs the default (the whole analysis of real frames, bit for bit).
"""

from __future__ import annotations

import json
import subprocess
import sys
import warnings
from pathlib import Path

import highspy
import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial import ConvexHull

from ecmp_viz.analysis.capture import at_section
from ecmp_viz.analysis.limiting import SupportLP
from ecmp_viz.errors import InvalidFrameError
from ecmp_viz.geometry import polygon as poly
from ecmp_viz.geometry.coherent import CoherentProjector
from ecmp_viz.geometry.constraints import KINDS, _surface_rows_local, contact_inequalities
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.geometry.projection import new_ipm_highs
from ecmp_viz.geometry.shadow import _reduce
from ecmp_viz.geometry.wrench import build_wrench_polyhedron
from ecmp_viz.pipeline.analyze import frame_input
from loaders.reader import LogReader
from tests.conftest import foot

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "assets" / "demo"


def _frames(name: str, start: int, n: int) -> list:
    path = DEMO / name
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with LogReader(path) as log:
            return [
                frame_input(log.frame(i), log.meta, str(path), None)
                for i in range(start, start + n)
            ]


def _highslp_model(P, n):  # noqa: ANN001, ANN202
    """The support LP as the code before this round built it: a ``HighsLp`` field by field."""
    E = P.E
    scale = 1.0 / float(np.abs(E).max())
    A = P.A * scale
    nu = np.linalg.norm(A, axis=1)
    nu[nu == 0] = 1.0
    C = P.C * scale
    en = np.linalg.norm(C, axis=1)
    en[en == 0] = 1.0
    C, d = C / en[:, None], P.d / en
    M = np.vstack([A / nu[:, None], C])
    inf = highspy.kHighsInf
    lp = highspy.HighsLp()
    N, m = E.shape[1], len(P.b)
    lp.num_col_, lp.num_row_ = N, M.shape[0]
    lp.col_cost_ = (n @ E) * scale
    lp.col_lower_, lp.col_upper_ = np.full(N, -inf), np.full(N, inf)
    lp.row_lower_ = np.concatenate([np.full(m, -inf), d])
    lp.row_upper_ = np.concatenate([P.b / nu, d])
    cols, rows = np.nonzero(M.T)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_ = np.searchsorted(cols, np.arange(N + 1)).astype(np.int32)
    lp.a_matrix_.index_ = rows.astype(np.int32)
    lp.a_matrix_.value_ = M[rows, cols]
    lp.a_matrix_.num_col_, lp.a_matrix_.num_row_ = N, M.shape[0]
    lp.sense_ = highspy.ObjSense.kMaximize
    return lp, scale, nu, m


#: The interior point's accuracy without crossover on these LPs [m].
IPM_TOL_M = 1e-7


def test_support_lp_as_arrays_is_the_highslp_model():
    """The interior point's (w, y) bit for bit as with the HighsLp model, on double-stance
    frames during a push (directions all around), and the optimal value is scipy's
    simplex optimum of max n·(E w) s.t. A w <= b, C w = d (to the interior point's
    accuracy without crossover, IPM_TOL_M)."""
    solved = 0
    for inp in _frames("balance-push.mcap", 55, 12):
        P = build_wrench_polyhedron(inp.frame)
        for ang in np.linspace(0.0, 2.0 * np.pi, 5, endpoint=False):
            n = np.array([np.cos(ang), np.sin(ang)])
            h0, w, y = SupportLP(P, n, new_ipm_highs()).solve()  # type: ignore[misc]
            lp, scale, nu, m = _highslp_model(P, n)
            h = new_ipm_highs()
            h.passModel(lp)
            h.run()
            sol = h.getSolution()
            assert np.array_equal(np.asarray(sol.col_value) * scale, w)
            assert np.array_equal(np.asarray(sol.row_dual)[:m] / nu, y)
            ref = linprog(
                -(n @ P.E),
                A_ub=P.A,
                b_ub=P.b,
                A_eq=P.C,
                b_eq=P.d,
                bounds=(None, None),
                method="highs-ds",
            )
            assert ref.status == 0
            assert h0 == pytest.approx(-ref.fun, abs=IPM_TOL_M)
            solved += 1
    assert solved == 60


def test_a_frames_sections_share_their_reduction():
    """The ankle, modulated and ground sections of a frame differ only in d: the
    projector reduces their rows once, and each reduction is a fresh one's, bit for bit."""
    for inp in _frames("balance-push.mcap", 60, 5):
        fr = inp.frame
        P = build_wrench_polyhedron(fr)
        proj = CoherentProjector()
        sections = [
            at_section(P, fr, e_z, tau).section(fr.com[:2])
            for e_z, tau in [
                (fr.e_z, fr.tau_c),
                (0.0, np.zeros(3)),
                (-0.1, np.array([1.0, -2.0, 0.5])),
            ]
        ]
        rows = []
        for sec in sections:
            cached = _reduce(sec, proj._reduce_rows)
            fresh = _reduce(sec)
            for f in ("G", "h", "M", "m0", "box_rows"):
                assert np.array_equal(getattr(cached, f), getattr(fresh, f)), f
            rows.append(proj._rows[-1][-1])
        assert len(proj._rows) == 1 and rows[0] is rows[1] is rows[2]


def test_cached_sole_rows_are_the_rows_written_out():
    """A sole's rows at any pose: the cached local rows rotated, as written out in
    constraints.py; the cache is read-only and the returned b may be changed."""
    c = foot("l", (0.1, 0.1, 0.0), mu=0.7)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        w_, x, y, z = q
        R = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w_), 2 * (x * z + y * w_)],
                [2 * (x * y + z * w_), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w_)],
                [2 * (x * z - y * w_), 2 * (y * z + x * w_), 1 - 2 * (x * x + y * y)],
            ]
        )
        cc = c.transformed(R, rng.normal(size=3))
        for kinds in (None, ("cop",), ("friction", "torsion_upper")):
            A, b = contact_inequalities(cc, kinds)
            blocks = [_surface_rows_local(cc, "unilateral")]
            blocks += [_surface_rows_local(cc, k) for k in (kinds or KINDS)]
            A_l = np.vstack([a for a, _ in blocks])
            Rw = cc.R_world_contact
            assert np.array_equal(A, np.hstack([A_l[:, :3] @ Rw.T, A_l[:, 3:] @ Rw.T]))
            assert np.array_equal(b, np.concatenate([bb for _, bb in blocks]))
            b[:] = 99.0  # the caller's copy
    assert not np.any(contact_inequalities(c)[1] == 99.0)


def test_convex_hull_sort_and_hull_against_numpy_and_qhull():
    rng = np.random.default_rng(5)
    for _ in range(300):
        pts = np.round(rng.normal(size=(int(rng.integers(1, 20)), 2)), 1)
        pts = np.vstack([pts, pts[: len(pts) // 2]])  # duplicates
        assert np.array_equal(poly._unique_rows(pts), np.unique(pts, axis=0))
    for _ in range(100):
        pts = rng.normal(size=(int(rng.integers(3, 30)), 2))
        hull = poly.convex_hull(pts)
        ref = pts[ConvexHull(pts).vertices]  # Qhull, CCW
        assert len(hull) == len(ref)
        assert poly.area(hull) == pytest.approx(ConvexHull(pts).volume, rel=1e-12)
        assert {tuple(p) for p in hull} == {tuple(p) for p in ref}


def test_clip_halfplane_keeps_exactly_the_half_plane():
    rng = np.random.default_rng(7)
    for _ in range(200):
        P = poly.convex_hull(rng.normal(size=(12, 2)))
        n = rng.normal(size=2)
        n /= np.linalg.norm(n)
        off = float(rng.normal() * 0.5)
        out = poly.clip_halfplane(P, n, off)
        if len(out) == 0:
            assert np.all(P @ n < off)
            continue
        assert np.all(out @ n >= off - 1e-12)
        # the clipped part's area by the shoelace formula on the half-plane's own
        # intersection points (Sutherland-Hodgman written independently)
        pts = []
        k = len(P)
        for i in range(k):
            a, b = P[i], P[(i + 1) % k]
            sa, sb = a @ n - off, b @ n - off
            if sa >= 0:
                pts.append(a)
            if (sa >= 0) != (sb >= 0):
                pts.append(a + (sa / (sa - sb)) * (b - a))
        assert poly.area(out) == pytest.approx(poly.area(np.array(pts)), rel=1e-9, abs=1e-15)


def test_frame_replace_validates_what_changes():
    fr = _frames("balance-push.mcap", 60, 1)[0].frame
    new = fr.replace(e_z=0.05, tau_c=[1.0, 2.0, 3.0])
    full = Frame(
        **{
            **{k: getattr(fr, k) for k in fr.__dataclass_fields__},
            "e_z": 0.05,
            "tau_c": [1.0, 2.0, 3.0],
        }
    )
    for k in fr.__dataclass_fields__:
        a, b = getattr(new, k), getattr(full, k)
        if isinstance(a, np.ndarray):
            assert np.array_equal(a, b) and not a.flags.writeable
        else:
            assert a == b, k
    assert fr.e_z != 0.05  # the original is unchanged
    with pytest.raises(InvalidFrameError):
        fr.replace(e_z=float("nan"))
    with pytest.raises(InvalidFrameError):
        fr.replace(tau_c=[1.0, 2.0])
    with pytest.raises(InvalidFrameError):
        fr.replace(contacts=(fr.contacts[0], fr.contacts[0]))
    with pytest.raises(InvalidFrameError):
        fr.replace(dcm=None)  # the desired DCM stays: needs the measured one
    with pytest.raises(TypeError):
        fr.replace(height=1.0)


_DIGEST = """
import json, sys, warnings
import numpy as np
from ecmp_viz.analysis.frame_analysis import analyze_frame
from ecmp_viz.geometry.coherent import CoherentProjector
from ecmp_viz.pipeline.analyze import frame_input
from ecmp_viz.pipeline.blas import blas_threads, single_threaded_blas
from loaders.reader import LogReader
if sys.argv[1] == "1":
    assert single_threaded_blas() >= 1 and set(blas_threads()) == {1}
path = sys.argv[2]
out = []
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    with LogReader(path) as log:
        proj = CoherentProjector()
        for i in range(55, 75):
            r = analyze_frame(frame_input(log.frame(i), log.meta, path, None), projector=proj)
            out.append([r.feasible.tolist(), r.ankle.tolist(), r.limiting, r.limiting_info.contact,
                        [list(a) for a in r.limiting_info.active], r.capture_margin_ankle])
print(json.dumps(out))
"""


def test_one_blas_thread_gives_the_same_analysis():
    """analyze_log's workers run OpenBLAS on one thread: the analysis of real frames is
    the default's, bit for bit (each in its own process: the setting is per process)."""
    res = {}
    for threads in ("0", "1"):
        cmd = [sys.executable, "-c", _DIGEST, threads, str(DEMO / "balance-push.mcap")]
        res[threads] = json.loads(
            subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT, text=True).stdout
        )
    assert res["0"] == res["1"]
    assert sum(r[2] is not None for r in res["1"]) >= 15


def test_a_borrowed_memo_is_certified_or_refused():
    """A slot without a memo of its own replays the memo answered just before (another
    section of the same rows) only under the certificate: near sections are then
    answered without a walk, far ones walk, and every polygon is the fresh walk's."""
    from ecmp_viz.geometry.shadow import project_auto

    proj = CoherentProjector()
    for k, inp in enumerate(_frames("balance-push.mcap", 55, 20)):
        fr = inp.frame
        P = build_wrench_polyhedron(fr)
        near = (fr.e_z + 1e-4, fr.tau_c + 0.01)
        far = (fr.e_z - 0.3, fr.tau_c + np.array([20.0, -30.0, 5.0]))
        for name, (e_z, tau) in [("a", (fr.e_z, fr.tau_c)), ("near", near), ("far", far)]:
            sec = at_section(P, fr, e_z, tau).section(fr.com[:2])
            got = proj.project((name, k), sec)  # a new slot each frame: no memo of its own
            ref = project_auto(sec)
            assert len(got.vertices) == len(ref.vertices), (k, name)
            assert poly.hausdorff(got.vertices, ref.vertices) <= 1e-9, (k, name)
    s = proj.stats
    assert s.borrowed >= 15, s  # the near sections (and some far ones: their bases hold)
    assert s.walked >= 20, s  # each frame's first section, and the far ones that fail
