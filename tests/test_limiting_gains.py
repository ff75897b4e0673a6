"""The limiting constraint by support gains (issue 17 goal 1, DESIGN.md contract 3).

``limiting_constraint`` weighs each (family, contact) group by h_G(ε) − h(0), the
support's gain when only G is relaxed by the relative amount ε (module doc of
``ecmp_viz.analysis.limiting``). Checked here:

- the gains and the label against a reference written from the paper: the rows of
  eqs. (2)-(9) on each sole's LOCAL wrench (tests/test_autopsy_sets.py's ``_problem``,
  another parametrisation than the code's world-aligned one), each group relaxed on
  those rows and every relaxed LP solved by scipy's HiGHS dual simplex and its
  interior point; shares within SHARE_TOL;
- the gain is monotone in ε (F only grows) and the label is the same at ε and ε/2 on
  real frames (the gains themselves are NOT linear in ε on a degenerate optimal
  face: benchmarks/limiting_warmstart.py prints how far from halving they are);
- the label and shares do not depend on the solver's path: the simplex from a fresh
  instance, with presolve off, the interior point with crossover, the basis guess
  or not, on the demo logs and a Talos rollout simulated in MuJoCo.
"""

from __future__ import annotations

import importlib.util
import math
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import foot, frame
from limiting_calls import limiting_calls
from scipy.optimize import linprog
from test_autopsy_sets import CASES, _problem

import ecmp_viz.analysis.limiting as L
from ecmp_viz.geometry.contacts import SurfaceContact
from ecmp_viz.geometry.projection import new_ipm_highs, new_simplex_highs
from ecmp_viz.pipeline.analyze import frame_input
from loaders.reader import LogReader

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "assets" / "demo"
#: Shares of the code vs the reference LPs (scipy's simplex at 1e-10 feasibility
#: tolerances; its interior point to 1e-8 relative gap: the gains are ~1e-5 m).
SHARE_TOL = {"highs-ds": 1e-6, "highs-ipm": 1e-3}
#: Shares of the code on two solver paths: both end on a basis evaluated exactly, but
#: optimal only to HiGHS' 1e-10 tolerances (gains ~1e-10 m apart of ~1e-5 m).
PATH_TOL = 1e-5
EPS = L.RELAX_EPS


def _ext(c: SurfaceContact, name: str) -> np.ndarray:
    """ext_i of the reference rows of one group (their order in _rows)."""
    x0, x1, y0, y1 = c.cop_box
    mt = c.mu / math.sqrt(2.0)
    if name == "cop":
        return np.array([(x1 - x0) / 2] * 2 + [(y1 - y0) / 2] * 2)
    if name == "friction":
        return np.full(4, mt)
    return np.full(4, mt * (c.half_length_x + c.half_length_y))


def _reference_gains(fr, n, method):  # noqa: ANN001, ANN202
    """{(family, contact): h_G(ε) − h(0)} on the local-wrench rows, by scipy."""
    groups, C, d, E, _e0 = _problem(fr)
    opts = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}
    opts = opts if method == "highs-ds" else {}
    by = {c.name: (i, c) for i, c in enumerate(fr.contacts)}

    def h(relax=None) -> float:  # noqa: ANN001
        A = np.vstack([a for a, _ in groups.values()]).copy()
        b = np.concatenate([bb for _, bb in groups.values()]).copy()
        row = 0
        for g, (a, _bb) in groups.items():
            if g == relax:
                i, c = by[g[1]]
                if g[0] == "unilateral":
                    b[row] += EPS * fr.mass * 9.81
                else:  # local f_z is column 2 of the sole's (f_l, τ_l)
                    A[row : row + len(a), 6 * i + 2] -= EPS * _ext(c, g[0])
            row += len(a)
        r = linprog(-(n @ E), A_ub=A, b_ub=b, A_eq=C, b_eq=d, bounds=(None, None),
                    method=method, options=opts)  # fmt: skip
        assert r.status == 0, r.message
        return -r.fun

    h0 = h()
    return {g: h(g) - h0 for g in groups if g[0] != "unilateral"}


def _reference_label(fr, gains):  # noqa: ANN001, ANN202
    """The largest family gain; within TIE_REL of it the PRIORITY order, then contacts
    (gains below GAIN_REL of the largest do not count: the definition's threshold)."""
    top = max(gains.values())
    live = {g: v for g, v in gains.items() if v > L.GAIN_MIN_M and v >= L.GAIN_REL * top}
    order = [c.name for c in fr.contacts]
    tied = [g for g, v in live.items() if v >= (1 - L.TIE_REL) * top]
    return min(tied, key=lambda g: (L.PRIORITY.index(g[0]), order.index(g[1]))), live


REF_CASES = [
    (CASES["single"], (0.3, 0.1)),
    (CASES["single"], (0.05, 0.3)),
    (CASES["double"], (0.0, -0.4)),
    (CASES["double"], (0.3, 0.02)),
    (CASES["low_mu"], (0.0, 0.3)),
    (dict(CASES["single"], com=(0.0, 0.1, 0.9), tau_c=(0.0, 0.0, 10.0)), (0.3, 0.1)),
    (CASES["tilted"], (0.35, 0.0)),
    (CASES["tilted"], (-0.1, -0.35)),
]


def _real_frames(name: str, frames: range):  # noqa: ANN202
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with LogReader(DEMO / name) as log:
            return [frame_input(log.frame(i), log.meta, str(DEMO / name), None) for i in frames]


def _check_against_reference(fr, p) -> int:  # noqa: ANN001
    lim = L.limiting_constraint(fr, p)
    assert lim.margin_m is not None and lim.margin_m < 0  # outside: n = (p − q)/|p − q|
    n = (p - lim.nearest_xy) / np.linalg.norm(p - lim.nearest_xy)
    for method, tol in SHARE_TOL.items():
        gains = _reference_gains(fr, n, method)
        (kind, contact), live = _reference_label(fr, gains)
        total = sum(live.values())
        ref = {g: v / total for g, v in live.items() if v / total > tol}
        got = {(k, c): s for k, c, s in lim.active if s > tol}
        assert set(ref) == set(got), (method, ref, got)
        for g in ref:
            assert abs(ref[g] - got[g]) <= tol, (method, g, ref[g], got[g])
        top = max(live.values())
        second = sorted(live.values())[-2] if len(live) > 1 else 0.0
        if not (1 - L.TIE_REL) * top * (1 - tol) <= second <= (1 - L.TIE_REL) * top * (1 + tol):
            assert (lim.constraint, lim.contact) == (kind, contact), (method, lim, live)
    return 1


@pytest.mark.parametrize("kw,probe", REF_CASES)
def test_gains_and_label_against_scipy_on_local_rows(kw, probe):
    _check_against_reference(frame(**kw), np.array(probe, float))


def test_gains_and_label_against_scipy_on_real_frames():
    """Double-stance frames of the demo push (the load split free) and the roller board,
    probes all around the feasible set."""
    done = 0
    for name, frames in (("balance-push.mcap", range(40, 400, 60)), ("roller-board.mcap", range(50, 350, 100))):  # fmt: skip
        for inp in _real_frames(name, frames):
            fr = inp.frame
            if not fr.contacts or not all(isinstance(c, SurfaceContact) for c in fr.contacts):
                continue
            for ang in np.linspace(0.0, 2 * np.pi, 4, endpoint=False):
                p = fr.com[:2] + 0.35 * np.array([np.cos(ang), np.sin(ang)])
                done += _check_against_reference(fr, p)
    assert done >= 30


def _shares(lim) -> dict:  # noqa: ANN001
    return {(k, c): s for k, c, s in lim.active}


def _same_on_every_path(calls: list) -> int:
    """Label and shares on the warm path vs fresh simplex, presolve off, IPM + crossover."""
    warm = new_simplex_highs()
    labelled = 0
    for fr, p, kw in calls:
        a = L.limiting_constraint(fr, p, highs=warm, **kw)
        for what in ("fresh", "presolve off", "ipm"):
            if what == "ipm":
                h = new_ipm_highs()
                h.setOptionValue("run_crossover", "on")
            else:
                h = new_simplex_highs()
                if what == "presolve off":
                    h.setOptionValue("presolve", "off")
            L._LAST_BASIS.clear()  # no basis guess: this solver decides
            b = L.limiting_constraint(fr, p, highs=h, **kw)
            assert (a.constraint, a.contact) == (b.constraint, b.contact), (what, a, b)
            sa, sb = _shares(a), _shares(b)
            assert all(abs(sa.get(g, 0.0) - sb.get(g, 0.0)) <= PATH_TOL for g in {*sa, *sb}), (
                what,
                sa,
                sb,
            )
        labelled += a.constraint is not None
    return labelled


@pytest.mark.parametrize(
    "name", ["balance-push.mcap", "multi-contact.mcap", "roller-board.mcap", "walk-push.mcap"]
)
def test_label_is_the_same_on_every_solver_path_demo_logs(name):
    assert _same_on_every_path(limiting_calls(DEMO / name, step=8)) >= 30


def test_label_is_the_same_on_every_solver_path_talos(tmp_path):
    """A Talos rollout simulated in MuJoCo (examples/talos_rollouts.py), sideways tip."""
    spec = importlib.util.spec_from_file_location("talos_rollouts", ROOT / "examples" / "talos_rollouts.py")  # fmt: skip
    gen = sys.modules.get("talos_rollouts")
    if gen is None:
        assert spec is not None and spec.loader is not None
        gen = importlib.util.module_from_spec(spec)
        sys.modules["talos_rollouts"] = gen
        spec.loader.exec_module(gen)
    if not gen.TALOS.is_file():
        pytest.skip("example-robot-data Talos URDF not installed")
    from loaders.rollout import import_rollout

    r = gen.simulate(gen.CASES["tip_sideways"])
    npz, _ = r.save(tmp_path)
    log = import_rollout(npz, gen.TALOS, tmp_path / "tip.mcap", feet=gen.feet_spec(r.case.mu))
    assert _same_on_every_path(limiting_calls(Path(log), step=5)) >= 20


def test_gain_is_monotone_in_eps_and_the_label_holds_at_half_eps():
    """F_G(ε/2) ⊆ F_G(ε) (the rows only loosen since f_z >= f_min >= 0), so each
    gain at ε/2 is at most the one at ε. The family named is the same at ε/2 on every
    frame; the contact too, except where two contacts of that family carry shares
    within NEAR_TIE of each other (both feet on their CoP edges with the load split
    free: there the finite ε decides, measured 1 such frame in 75)."""
    calls = limiting_calls(DEMO / "balance-push.mcap", step=10) + limiting_calls(
        DEMO / "roller-board.mcap", step=10
    )
    bv = L.block_values
    pairs: list[tuple[float, float]] = []

    def both(lp, blocks, eps, highs=None):  # noqa: ANN001, ANN202
        a, b = bv(lp, blocks, eps, highs), bv(lp, blocks, eps / 2, highs)
        if a is not None and b is not None and not blocks[0]:
            pairs.extend(zip(a[0][1:] - a[0][0], b[0][1:] - b[0][0]))
        return a

    L.block_values = both  # type: ignore[assignment]
    try:
        labels = [L.limiting_constraint(fr, p, **kw) for fr, p, kw in calls]
    finally:
        L.block_values = bv  # type: ignore[assignment]
    assert len(pairs) > 200
    for g1, g2 in pairs:
        assert -1e-12 <= g2 <= g1 + 1e-12, (g1, g2)
    eps0 = L.RELAX_EPS
    try:
        L.RELAX_EPS = eps0 / 2
        half = [L.limiting_constraint(fr, p, **kw) for fr, p, kw in calls]
    finally:
        L.RELAX_EPS = eps0
    flips = 0
    for a, b in zip(labels, half):
        assert a.constraint == b.constraint, (a, b)
        if a.contact != b.contact:
            flips += 1
            (k0, _c0, s0), (k1, _c1, s1) = a.active[:2]
            assert k0 == k1 == a.constraint and s1 >= (1 - NEAR_TIE) * s0, a
    assert flips <= 0.05 * len(calls)


#: Two contacts' shares this close (relative) are a near tie that ε may decide.
NEAR_TIE = 0.2


def test_a_point_contact_limits_only_when_no_family_gains():
    """Hand on the bar (experiment #4), the probe beyond the hand's side: a foot's
    family is named and the shares are the families' (point limits would count only
    if no family gained)."""
    from conftest import hand

    fr = frame([foot("left", (0.0, 0.1, 0.0)), foot("right", (0.0, -0.1, 0.0)), hand()])
    lim = L.limiting_constraint(fr, np.array([0.0, -0.6]))
    assert lim.constraint in ("cop", "friction", "torsion_upper", "torsion_lower"), lim
    assert lim.active and all(k not in ("point_limits", "unilateral") for k, _c, _s in lim.active)
    assert sum(s for _k, _c, s in lim.active) == pytest.approx(1.0, abs=1e-12)
