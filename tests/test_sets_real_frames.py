"""The set engine on real frames (issue 12): the two regressions, every bundled log,
an imported Talos log, the failure paths (qp, "unknown", the viewer's prefetch)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
from independent_lp import IndependentSetLP, check_polygon

from ecmp_viz import cli
from ecmp_viz.errors import SolverError
from ecmp_viz.geometry import fallback, shadow
from ecmp_viz.geometry import polygon as poly
from ecmp_viz.geometry.constraints import KINDS
from ecmp_viz.geometry.coplanar import CoplanarTolerance, snap_coplanar
from ecmp_viz.geometry.sets import compute_sets
from ecmp_viz.scenario import scenario_from_dict

DEMO = Path(__file__).resolve().parents[1] / "assets" / "demo"

#: The quiet-stance frame of an imported Talos rollout quoted in issue 12.
TALOS_FRAME = {
    "mass": 90.272192,
    "com": [-0.003162163301478665, 0.0012374567265328216, 0.8796836986455343],
    "delta_z": 0.8796840139574217,
    "e_z": 0.0015103857019447275,
    "tau_c": [-0.6199114771342179, -0.09218284974977475, 0.02299321148705201],
    "contacts": [
        {
            "type": "surface",
            "name": "left_foot",
            "position": [-0.0088382254135485, 0.08481406887660921, -5.423873759152764e-07],
            "rotation": [
                [0.9999999996923954, -1.3457886201591909e-05, -2.0834935322024286e-05],
                [1.3493240620035462e-05, 0.9999985586244042, 0.001697812429699265],
                [2.0812056324586434e-05, -0.0016978127103078058, 0.9999985584983906],
            ],
            "half_length_x": 0.105,
            "half_length_y": 0.065,
            "mu": 0.7,
            "f_min": 0.0,
        },
        {
            "type": "surface",
            "name": "right_foot",
            "position": [-0.008839287569106418, -0.08519246347350397, 3.1416309061171876e-07],
            "rotation": [
                [0.9999999999621928, 8.507885996098751e-06, -1.7972781708674114e-06],
                [-8.504808128857912e-06, 0.9999985453757205, 0.0017056301214448777],
                [1.811786863127712e-06, -0.0017056301060948864, 0.9999985454102714],
            ],
            "half_length_x": 0.105,
            "half_length_y": 0.065,
            "mu": 0.7,
            "f_min": 0.0,
        },
    ],
}


def _talos():
    return scenario_from_dict(TALOS_FRAME, source="issue-12").frame


def _roller_board_062():
    """roller-board.mcap at t = 0.62 s (the frame that raised 'support LP failed')."""
    from loaders.reader import LogReader

    with LogReader(DEMO / "roller-board.mcap") as log:
        t = log.times_ns
        i = int(np.searchsorted(t, t[0] + 620_000_000))
        assert t[i] - t[0] == 620_000_000
        sc = scenario_from_dict(log.frame(i).scenario_dict(log.meta), source="rb", where=f"[{i}]")
    return sc


@pytest.mark.parametrize("coplanar", [CoplanarTolerance(), None], ids=["snapped", "raw"])
def test_talos_torsion_upper_is_the_whole_clip_box(coplanar) -> None:
    # Rotational friction alone bounds nothing here: the set ∩ box is the box.
    frame = _talos()
    sets = compute_sets(frame, coplanar=coplanar)
    tu = sets.polygons["torsion_upper"]
    assert sets.unbounded["torsion_upper"]
    assert poly.area(tu) == pytest.approx(400.0, abs=1e-6)
    c = frame.com[:2]
    box = np.array([[10, 10], [-10, 10], [-10, -10], [10, -10.0]]) + c
    assert poly.hausdorff(tu, box) < 1e-8
    # The points of the issue, found feasible by an independent LP, are inside.
    lp = IndependentSetLP(snap_coplanar(frame, coplanar)[0], ("torsion_upper",))
    for p in ([0.05, 0.05], [1.0, 1.0], [9.0, 9.0]):
        assert lp.distance_inf(np.array(p)) < 1e-9
        assert poly.contains(tu, np.array(p))
    check_polygon(lp, tu, 1e-6)


def test_talos_frame_is_snapped_and_its_cop_set_bounded() -> None:
    frame = _talos()
    sets = compute_sets(frame)
    out = sets.to_json()
    assert out["snapped"] is True and not any(out["unknown"].values())
    assert not sets.unbounded["cop"]
    # The CoP set of two coplanar feet (eq. 52 at e_z ≈ 0, shifted by τ_c): its area is
    # that of the hull of the two soles, scaled by (1 - e_z/x_z)^2, to the µrad tilts.
    snapped, moved = snap_coplanar(frame)
    assert moved
    corners = np.vstack([c.corners_world[:, :2] for c in snapped.contacts])
    hull = poly.convex_hull(corners)
    z0 = snapped.contacts[0].position[2]
    scale = ((frame.com[2] - frame.e_z) / (frame.com[2] - z0)) ** 2
    assert poly.area(sets.polygons["cop"]) == pytest.approx(poly.area(hull) * scale, rel=1e-3)
    for k in KINDS:
        check_polygon(IndependentSetLP(snapped, (k,)), sets.polygons[k], 1e-6)
    # Without snapping the 1 µm / 0.1° noise makes the CoP-only set unbounded.
    assert compute_sets(frame, coplanar=None).unbounded["cop"]


def test_roller_board_062_computes_exactly() -> None:
    sc = _roller_board_062()
    sets = compute_sets(sc.frame, constraints=sc.constraints)
    assert sets.snapped and not sets.unknown
    snapped = snap_coplanar(sc.frame)[0]
    for k in KINDS:
        check_polygon(IndependentSetLP(snapped, (k,)), sets.polygons[k], 1e-6)
    check_polygon(IndependentSetLP(snapped, KINDS), sets.polygons["feasible"], 1e-6)
    # Unsnapped (feet 1e-10 m apart in height): the LPs of the CoP-only set are so
    # ill-conditioned that HiGHS (ours and scipy's) fails on them; the chain still
    # answers, and the well-posed feasible set is the snapped one.
    raw = compute_sets(sc.frame, constraints=sc.constraints, coplanar=None)
    assert not raw.unknown and "cop" in raw.fallbacks
    assert poly.hausdorff(raw.polygons["feasible"], sets.polygons["feasible"]) < 1e-6
    check_polygon(IndependentSetLP(sc.frame, KINDS), raw.polygons["feasible"], 1e-6)


def _all_frames(path: Path, rate_hz: float):
    from server.sources import frames_from_log

    return frames_from_log(path, rate_hz=rate_hz).frames


@pytest.mark.parametrize("log", sorted(p.name for p in DEMO.glob("*.mcap")))
def test_every_frame_of_every_bundled_log_computes(log: str) -> None:
    frames = _all_frames(DEMO / log, rate_hz=50.0)  # the viewer's rate: every 20 ms
    assert len(frames) >= 100
    t0 = time.perf_counter()
    for pf in frames:
        s = compute_sets(pf.scenario.frame, constraints=pf.scenario.constraints)
        assert not s.unknown, (log, pf.t_s, s.fallbacks)
        assert all(s.polygons[k] is not None for k in (*KINDS, "feasible"))
    dt = time.perf_counter() - t0
    print(f"{log}: {len(frames)} frames in {dt:.2f} s")


def test_every_frame_of_an_imported_talos_log_computes(tmp_path) -> None:
    from test_import_rollout import FEET, TALOS, _rollout_npz

    from loaders.rollout import import_rollout

    if not TALOS.is_file():
        pytest.skip("example-robot-data Talos URDF not installed")
    from loaders.reader import LogReader

    src = _rollout_npz(tmp_path)
    out = import_rollout(src, TALOS, tmp_path / "talos.mcap", feet=FEET)
    n_snapped = n_frames = 0
    with LogReader(out) as log:
        assert len(log.times_ns) >= 250
        for i in range(len(log.times_ns)):  # every frame of the log
            d = log.frame(i).scenario_dict(log.meta)
            if "dcm_desired" not in d:  # an imported log has no desired DCM
                d.pop("dcm", None)
            fr = scenario_from_dict(d, source=str(out), where=f"[{i}]")
            s = compute_sets(fr.frame, constraints=fr.constraints)
            assert not s.unknown, (i, s.fallbacks)
            n_snapped += s.snapped
            n_frames += 1
    assert n_frames >= 250 and n_snapped > 0  # double support on a flat floor: snapped


def test_qp_failure_is_a_typed_error_and_exit_2(tmp_path, capsys, monkeypatch) -> None:
    # The raw Talos frame makes Clarabel fail on eq. (61) (issue 12).
    with pytest.raises(SolverError, match="eq. 61"):
        compute_sets(_talos(), method="qp", directions=8, coplanar=None)
    # Through the CLI: exit 2, one stderr line naming the file, no traceback.
    import cvxpy as cp

    def fail(*a, **k):
        raise cp.error.SolverError("Solver 'CLARABEL' failed.")

    monkeypatch.setattr(cp.Problem, "solve", fail)
    f = tmp_path / "talos.json"
    f.write_text(json.dumps(TALOS_FRAME))
    assert cli.main(["sets", str(f), "--method", "qp", "--directions", "4"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(f) in err[0] and "eq. 61" in err[0], err


def test_unknown_only_when_every_method_fails(monkeypatch) -> None:
    frame = _talos()

    def broken(*a, **k):
        raise SolverError("injected")

    def walk_fails(*a, **k):
        raise shadow.ShadowVertexError("injected walk failure")

    monkeypatch.setattr(shadow, "_rotate", walk_fails)
    monkeypatch.setattr(fallback, "expand_polygon", lambda *a, **k: broken())
    sets = compute_sets(frame, constraints=["cop", "friction"])
    assert sets.unknown == frozenset({*KINDS, "feasible"})
    out = sets.to_json()
    assert out["polygons"]["cop"] is None  # not [] (which would mean infeasible)
    assert out["unknown"]["cop"] is True
    why = sets.fallbacks["cop"]
    assert "injected walk failure" in why and "clarabel: SolverError: injected" in why


def test_fast_path_programming_errors_propagate(monkeypatch) -> None:
    monkeypatch.setattr(shadow, "_rotate", lambda *a, **k: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        compute_sets(_talos())


def test_each_fallback_is_counted_and_logged(caplog) -> None:
    import logging

    sc = _roller_board_062()
    with caplog.at_level(logging.DEBUG, logger="ecmp_viz.geometry"):
        sets = compute_sets(sc.frame, constraints=sc.constraints, coplanar=None)
    assert sets.fallbacks
    logged = [r for r in caplog.records if "falling back" in r.getMessage()]
    assert len(logged) == len(sets.fallbacks)


def test_clarabel_step_agrees_with_the_reference() -> None:
    # The last step of the chain computes the same set (to its 1e-7 m tolerance).
    from ecmp_viz.geometry.projection import project
    from ecmp_viz.geometry.wrench import build_wrench_polyhedron

    frame = snap_coplanar(_talos())[0]
    for kinds in (("cop",), KINDS):
        P = build_wrench_polyhedron(frame, kinds)
        S = P.section(frame.com[:2])
        o = fallback.ClarabelSupport(S)
        v = fallback.expand_polygon(o, tol=fallback.CLARABEL_TOL)
        assert poly.hausdorff(v, project(S).vertices) < 1e-6


def test_prefetch_survives_a_failing_frame() -> None:
    from server.playback import PlaybackFrame, SetsCache

    sc = scenario_from_dict(TALOS_FRAME, source="t")
    frames = [PlaybackFrame(t_s=0.01 * i, scenario=sc) for i in range(4)]
    calls: list[int] = []

    def compute(s):
        calls.append(len(calls))
        if len(calls) == 2:
            raise RuntimeError("boom")
        return compute_sets(s.frame)

    cache = SetsCache(frames, compute=compute)
    cache.prefetch()
    cache._thread.join(timeout=60)
    assert len(calls) == 4 and len(cache) == 3
    assert cache.status(1).startswith("error: RuntimeError: boom")
    assert [cache.status(i) for i in (0, 2, 3)] == ["ok"] * 3


def test_balance_push_3s_cop_set_is_not_the_broken_reference_one() -> None:
    # At t = 3.0 s HiGHS called a support LP "optimal" at |w| ~ 1e15 with rows
    # violated by 1e6: the reference polygon came out 100 m² too large. The oracle
    # now checks its answers; the default path agrees with the independent LP.
    from ecmp_viz.geometry.projection import project
    from ecmp_viz.geometry.wrench import build_wrench_polyhedron

    frames = _all_frames(DEMO / "balance-push.mcap", rate_hz=10.0)
    pf = next(p for p in frames if abs(p.t_s - 3.0) < 1e-9)
    sets = compute_sets(pf.scenario.frame, constraints=pf.scenario.constraints)
    frame = snap_coplanar(pf.scenario.frame)[0]
    lp = IndependentSetLP(frame, ("cop",))
    check_polygon(lp, sets.polygons["cop"], 1e-6)
    P = build_wrench_polyhedron(frame, ("cop",))
    try:
        ref = project(P.section(frame.com[:2]))
    except SolverError:
        return  # refused, not wrong
    check_polygon(lp, ref.vertices, 1e-6)
