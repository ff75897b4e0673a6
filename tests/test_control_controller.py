"""The controller alone (no simulator): one tick at rest, and the stand-in law's V̇.

Independent references: at rest over the standing posture the commanded CoM force
is m g ẑ (eq. 94 with e = x − Δz ẑ and b² = Δz/g, eq. 12), and the QP's contact
wrenches carry it; the stand-in law's V̇ is V̇ = Δξ·Δξ̇ with
Δξ̇ = (ξ − e_cmd)/b − (ξ^d − e^d)/b (eq. 14 for the DCM and its reference,
eq. 49), computed here from the definitions, not from the law's formula.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ecmp_viz.control.controller import Controller
from ecmp_viz.control.law import StandinBalance, law_for
from ecmp_viz.control.setup import ControllerConfig, standing_setup
from ecmp_viz.control.state import (
    CentroidalState,
    Estimate,
    Reference,
    RobotMeasurement,
    frozen_map,
)
from ecmp_viz.model.robot import RobotModel
from ecmp_viz.spatial import GRAVITY_MPS2 as GRAVITY
from ecmp_viz.wbc.balance import DcmBalance

SOLES = {
    "left": (np.array([0.02, 0.09, 0.0]), np.eye(3)),
    "right": (np.array([0.02, -0.09, 0.0]), np.eye(3)),
}


@pytest.fixture(scope="module")
def standing():
    robot = RobotModel.toro()
    return robot, standing_setup(robot, SOLES)


def test_one_tick_at_rest_commands_and_carries_the_weight(standing):
    robot, setup = standing
    ctl = Controller(robot, ControllerConfig(), setup)
    cmd, tick = ctl.step(RobotMeasurement(setup.q_ref.copy(), np.zeros(robot.nv)), 0.0)
    mg = robot.mass * GRAVITY
    # b² = Δz/g (eq. 12) and e^d = x^d − Δz ẑ: f_cmd = m/b² (x − e) = m g ẑ (eq. 94)
    assert setup.b**2 == pytest.approx(setup.delta_z / GRAVITY, rel=1e-12)
    np.testing.assert_allclose(tick.balance.f_cmd, [0.0, 0.0, mg], atol=1e-6 * mg)
    assert tick.balance.phase == "nominal" and not tick.balance.fallback
    assert tick.wbc.status == 1 and cmd.tau.shape == (robot.nv - 6,)
    total = sum(w[:3] for w in tick.wbc.wrenches.values())
    np.testing.assert_allclose(total, [0.0, 0.0, mg], atol=1e-3 * mg)  # the feet carry m g
    assert tick.gait is None and tick.angular_momentum.shape == (3,)
    np.testing.assert_allclose(tick.delta_e_ankle_xy, 0.0, atol=1e-9)


def test_standin_vdot_is_the_derivative_of_the_dcm_error(standing):
    robot, setup = standing
    rng = np.random.default_rng(7)
    law = StandinBalance(DcmBalance(k_dcm=4.0))
    assert isinstance(law_for("standin", 4.0, 1.0, 4.0), StandinBalance)
    b, m = setup.b, robot.mass
    for _ in range(20):
        com = setup.com_desired + rng.normal(0, 0.02, 3)
        vel = rng.normal(0, 0.2, 3)
        xi = com + b * vel
        c = CentroidalState(com, vel, xi, np.zeros(3))
        est = Estimate(c, frozen_map({}), np.eye(3), np.zeros(3), (np.zeros(3), np.eye(3)))
        ref = Reference(setup.dcm_rest, setup.ecmp_rest, np.eye(3), b, m)
        out = law(est, ref, ())
        dxi = (xi - ref.dcm_desired)[:2]
        dxi_dot = ((xi - out.e_cmd) / b - (ref.dcm_desired - ref.ecmp_desired) / b)[:2]
        assert out.vdot[3] == pytest.approx(float(dxi @ dxi_dot), rel=1e-9, abs=1e-12)
        assert out.vdot[0] == pytest.approx(-4.0 * float(dxi @ dxi), rel=1e-12, abs=1e-15)
        assert np.isnan(out.vdot[2]) and out.phase == "nominal"
        np.testing.assert_array_equal(out.e_ankle_xy, out.e_cmd[:2])


def test_the_controller_rejects_a_config_its_contacts_refuse(standing):
    from ecmp_viz.errors import EcmpVizError

    robot, setup = standing
    ctl = Controller(robot, ControllerConfig(), setup)
    tasks, cfg = ctl.contact_tasks, ctl.config
    with pytest.raises(EcmpVizError):
        ctl.set_config(replace(cfg, mu=-1.0), contacts=True, new_law=False)
    assert ctl.config is cfg and ctl.contact_tasks is tasks


def test_the_recovery_law_gets_the_wbc_switches_and_gains(standing):
    # the realisation QP (balance_law.RecoveryBalance._realisable) weighs τ_c and e_z
    # like the whole-body QP: the law must see the controller's switches and gains,
    # also after a live change of the strategies (a new law)
    from ecmp_viz.control.balance_law import RecoveryBalance
    from ecmp_viz.wbc.qp import Strategies, WbcGains

    robot, setup = standing
    gains = WbcGains(w_torque=3.0)
    ctl = Controller(robot, ControllerConfig(wbc_gains=gains), setup)
    law = ctl.law
    assert isinstance(law, RecoveryBalance)
    assert law.wbc_gains is ctl.wbc.gains and law.wbc_gains.w_torque == 3.0
    assert law.strategies == ctl.config.strategies
    off = Strategies(hip=False, height=True)
    ctl.set_config(replace(ctl.config, strategies=off), contacts=False, new_law=True)
    assert isinstance(ctl.law, RecoveryBalance) and ctl.law is not law
    assert ctl.law.strategies == off and ctl.law.wbc_gains is ctl.wbc.gains
