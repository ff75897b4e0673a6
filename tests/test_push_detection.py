"""Pushes from imported rollouts: momentum balance with forces, a ZMP bound without, no impacts.

The rollouts are simulated here in MuJoCo (a PD-standing Talos, see
``test_import_rollout.simulate_talos``); the true push is the force MuJoCo
applied, which the importer is not given.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_import_rollout import DT, FEET, TALOS, simulate_talos  # noqa: E402

from ecmp_viz.analysis.summary import Series, SupportSeries, push_events, zmp_push_bound  # noqa: E402
from loaders.rollout import import_rollout  # noqa: E402

pytestmark = pytest.mark.skipif(not TALOS.is_file(), reason="example-robot-data not installed")
PUSH_N, PUSH = 500.0, slice(100, 125)
TRUE_IMPULSE = PUSH_N * (PUSH.stop - PUSH.start) * DT  # 25 N·s


def _log(tmp, name, arrays, forces):
    keep = {k: v for k, v in arrays.items() if k != "push_force_N"}  # the push is not logged
    if not forces:
        keep = {k: v for k, v in keep.items() if k not in ("contact_forces", "contact_names")}
    p = tmp / f"{name}.npz"
    np.savez(p, **keep)
    return import_rollout(p, TALOS, tmp / f"{name}.mcap", feet=FEET)


def _pushes(log):
    from ecmp_viz.pipeline.analyze import _series
    from loaders.reader import LogReader

    with LogReader(log) as r:
        s = _series(r, 1)[0]
    return push_events(s)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("push")
    _p, strong, _c, _m = simulate_talos(tmp / "strong.npz", push_N=PUSH_N, push=PUSH, steps=260)
    _p, drop, _c, _m = simulate_talos(tmp / "drop.npz", push_N=0.0, drop_m=0.03, steps=260)
    return tmp, strong, drop


def test_push_from_the_momentum_balance_with_forces(runs):
    tmp, strong, _ = runs
    (p,) = _pushes(_log(tmp, "strong_f", strong, True))
    assert p.source == "estimated"
    assert p.impulse_Ns == pytest.approx(TRUE_IMPULSE, rel=0.05)
    assert abs(p.direction_deg) < 2.0
    assert p.t_start_s <= (PUSH.start + 5) * DT and p.t_end_s >= (PUSH.stop - 5) * DT


def test_push_without_forces_is_a_lower_bound_from_the_zmp(runs):
    """Without forces only the part the feet cannot explain is seen: a lower bound."""
    tmp, strong, _ = runs
    (p,) = _pushes(_log(tmp, "strong_nf", strong, False))
    assert p.source == "zmp_bound"
    assert 0.5 * TRUE_IMPULSE < p.impulse_Ns <= 1.05 * TRUE_IMPULSE
    assert abs(p.direction_deg) < 5.0


def test_touchdown_impacts_are_not_pushes(runs):
    """Dropped 3 cm onto its feet: the landing is no push, with or without forces."""
    tmp, _, drop = runs
    assert _pushes(_log(tmp, "drop_f", drop, True)) == []
    assert _pushes(_log(tmp, "drop_nf", drop, False)) == []


def test_cli_summary_lists_the_bound(runs, tmp_path):
    from ecmp_viz import cli

    tmp, strong, _ = runs
    log = _log(tmp, "strong_cli", strong, False)
    assert cli.main(["analyze", str(log), "--out", str(tmp_path / "r"), "--rate", "5"]) == 0
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert [p["source"] for p in s["pushes"]] == ["zmp_bound"]


class _C:
    """A contact state as the log reader gives it (level square sole)."""

    def __init__(self, xy, half=0.1):
        self.active, self.position_m = True, np.array([xy[0], xy[1], 0.0])
        self.half_length_x_m = self.half_length_y_m = half
        self.R_world_contact = np.eye(3)


def test_zmp_bound_matches_the_analytic_formula():
    """CoM 1 m above a ±0.1 m square, ẍ = 2 m/s²: ZMP at −2/9.81 m, F = m g (−0.1 − p) / 1."""
    n, m = 50, 100.0
    t_ns = np.arange(n) * 10_000_000
    t = t_ns * 1e-9
    vel = np.zeros((n, 3))
    vel[:, 0] = 2.0 * t
    com = np.zeros((n, 3))
    com[:, 2] = 1.0
    s = Series(
        t_ns=t_ns,
        com=com,
        com_vel=vel,
        dcm_error=np.full(n, np.nan),
        e_z=np.zeros(n),
        tau_c=np.zeros((n, 3)),
        mass=m,
        support=SupportSeries.from_contacts([[_C((0.0, 0.0))] for _ in range(n)]),
    )
    acc = np.gradient(vel, t, axis=0)
    f = zmp_push_bound(s, acc)
    p_x = -1.0 * 2.0 / 9.81
    np.testing.assert_allclose(f[:, 0], m * 9.81 * (-0.1 - p_x) / 1.0, rtol=1e-9)
    np.testing.assert_allclose(f[:, 1:], 0.0, atol=1e-12)
    # inside the sole (ẍ = 0.5: ZMP at −0.051 m): the feet explain it, no bound
    s.com_vel[:, 0] = 0.5 * t
    assert np.all(zmp_push_bound(s, np.gradient(s.com_vel, t, axis=0)) == 0)
