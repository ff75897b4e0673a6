"""World elements and pushes: checked against physics (momentum) and geometry."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from ecmp_viz.model.robot import RobotModel
from ecmp_viz.sim.bridge import StateMap
from ecmp_viz.sim.runner import ScenarioNotFoundError, Simulation, scenario
from ecmp_viz.sim.world import (
    BAR_CONTACT_POINT,
    Push,
    WorldConfig,
    WorldConfigError,
    apply_push,
    board_velocity,
    build_world,
)


@pytest.mark.parametrize("profile", ["half_sine", "trapezoid"])
def test_push_impulse_by_quadrature(profile):
    p = Push(100.0, 90.0, 0.2, 0.5, profile=profile)
    t = np.linspace(0.4, 0.8, 400001)
    mag = np.array([p.magnitude(x) for x in t])
    assert np.trapezoid(mag, t) == pytest.approx(p.impulse_Ns, rel=1e-5)
    np.testing.assert_allclose(p.force(0.6), [0.0, 100.0, 0.0], atol=1e-12)
    assert p.magnitude(0.49) == 0.0 and p.magnitude(0.71) == 0.0


def test_push_changes_momentum_by_its_impulse():
    """Zero gravity, no contact: Δ(m ẋ_com) = ∫ f dt, Δl_c = ∫ (p_site − x) × f dt."""
    robot = RobotModel.toro()
    m = build_world(WorldConfig())
    m.opt.gravity[:] = 0.0
    d = mujoco.MjData(m)
    smap = StateMap(m, robot)
    q = robot.standing_configuration()
    q[2] += 3.0
    smap.to_mujoco(q, np.zeros(robot.nv), d)
    mujoco.mj_forward(m, d)
    push = Push(80.0, 30.0, 0.05, 0.01)
    expected_l = np.zeros(3)
    for _ in range(80):
        f = apply_push(m, d, push, d.time)
        qq, _ = smap.to_pinocchio(d)
        expected_l += np.cross(d.site_xpos[m.site("pelvis_push").id] - robot.com(qq), f) * 1e-3
        mujoco.mj_step(m, d)
    qq, vv = smap.to_pinocchio(d)
    h = robot.centroidal_momentum(qq, vv)
    expected_p = push.impulse_Ns * np.array(
        [math.cos(math.radians(30)), math.sin(math.radians(30)), 0]
    )
    np.testing.assert_allclose(h[:3], expected_p, rtol=2e-3, atol=2e-3)
    np.testing.assert_allclose(h[3:], expected_l, rtol=0.05, atol=0.02)


def test_cli_push_parsing():
    p = Push.from_cli("102.7,180,0.5,0.6")
    assert (p.peak_N, p.direction_deg, p.duration_s, p.start_s) == (102.7, 180.0, 0.5, 0.6)
    with pytest.raises(WorldConfigError):
        Push.from_cli("1,2,3")
    with pytest.raises(WorldConfigError):
        Push(-1.0, 0.0, 0.1, 0.0)


def test_wedge_stance_is_non_coplanar():
    sim = Simulation(scenario("balance-push", push=None))
    p_l, R_l = sim.setup.sole_init["left_sole"]
    p_r, R_r = sim.setup.sole_init["right_sole"]
    tilt = math.degrees(math.acos(R_l[:, 2] @ R_r[:, 2]))
    assert tilt == pytest.approx(12.0, abs=1e-6)
    # the left sole box touches the wedge, the right one the floor, no other contact
    m, d = sim.m, sim.d
    pairs = {(m.geom(int(c.geom1)).name, m.geom(int(c.geom2)).name) for c in d.contact[: d.ncon]}
    names = {frozenset(p) for p in pairs}
    assert frozenset(("wedge", "left_sole_geom")) in names
    assert frozenset(("floor", "right_sole_geom")) in names
    assert all(("sole" in a) or ("sole" in b) for a, b in pairs)


def test_roller_board_friction_is_the_boards():
    free = WorldConfig(roller_board=True, board_mass_kg=40.0, board_drive="force")
    sim = Simulation(scenario("roller-board", world=free, push=None))
    m, d = sim.m, sim.d
    mus = {}
    for c in d.contact[: d.ncon]:
        key = frozenset((m.geom(int(c.geom1)).name, m.geom(int(c.geom2)).name))
        mus[key] = float(c.friction[0])
    assert mus[frozenset(("floor", "board_bottom"))] == pytest.approx(0.09)
    assert mus[frozenset(("board_top", "left_sole_geom"))] == pytest.approx(0.8)


def test_velocity_driven_board_carries_the_push_impulse():
    """The guided board follows v = ∫ f dt / m_robot (no floor contact, no vertical play);
    the reference DCM moves with it: ξ^d = x^d + Δp_board + b v_board."""
    sim = Simulation(scenario("roller-board"))
    m, d = sim.m, sim.d
    assert not any(
        {m.geom(int(c.geom1)).name, m.geom(int(c.geom2)).name} >= {"floor", "board_bottom"}
        for c in d.contact[: d.ncon]
    )
    push = sim.config.push
    rec = sim.run(push.start_s + push.duration_s + 0.05)
    v = board_velocity(m, d)
    expected = push.impulse_Ns / sim.robot.mass * push.direction
    # a stiff P servo (500 1/s): the feet's ~50 N on a 40 kg board leave ~1 % of lag
    np.testing.assert_allclose(v[:3], expected, atol=0.02 * np.linalg.norm(expected))
    np.testing.assert_allclose(v[3:], 0.0, atol=1e-12)
    assert abs(rec["support_pos"][-1, 2] - rec["support_pos"][0, 2]) < 1e-9
    shift = rec["support_pos"][-1] - rec["support_pos"][0]
    v_last = (rec["support_pos"][-1] - rec["support_pos"][-2]) / m.opt.timestep
    np.testing.assert_allclose(
        rec["dcm_desired"][-1, :2],
        sim.setup.com_desired[:2] + shift[:2] + sim.b * v_last[:2],
        atol=1e-5,
    )
    # the logged push is f(t) at the board (the force that would carry the robot along)
    k = int(np.argmax(np.linalg.norm(rec["push_force"], axis=1)))
    assert np.linalg.norm(rec["push_force"][k]) == pytest.approx(push.peak_N, rel=1e-3)


def test_bar_grasp_holds_the_hand_at_the_bar_point():
    sim = Simulation(scenario("multi-contact", push=None))
    m, d = sim.m, sim.d
    np.testing.assert_allclose(d.site_xpos[m.site("right_hand").id], BAR_CONTACT_POINT, atol=5e-5)
    assert d.eq_active[m.equality("right_hand_grasp").id] == 1


def test_unknown_scenario_lists_names():
    with pytest.raises(ScenarioNotFoundError, match="balance-push"):
        scenario("walk-on-moon")
