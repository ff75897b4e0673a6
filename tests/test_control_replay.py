"""The controller as a library: MuJoCo-free, and replayed on states read back from a log.

A short simulated run is written to MCAP (``ecmp_viz.pipeline.sim_log.write_log``). A child
process in which ``import mujoco`` fails reads the log with ``loaders.reader``,
builds the controller from the scenario catalogue (stance IK, pinocchio only),
feeds it each logged tick's state (``Frame.state.measurement``, with the previous
tick's logged sole wrenches for touchdown detection) and reports the largest
differences between what it commands and what the log (and the run's torques)
hold. The logged state is exact (%.17g) except the base velocities, which the
log holds in the world frame: Rᵀ (R v) differs from v by ~1e-16 relative, so
the commands agree to floating-point tolerance, not bit for bit.
"""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

# the log is made by a simulation (mujoco, a required dependency); the replay runs without it

ROOT = Path(__file__).resolve().parents[1]

#: Command tolerances of the replay [m], [N·m], [m²/s]: the base-velocity round trip
#: through the world frame (~1e-16 relative) amplified by the QPs' conditioning.
TOL_ECMP_M = 1e-9
TOL_TAU_C_NM = 1e-7
TOL_VDOT = 1e-8
TOL_TORQUE_NM = 1e-5

REPLAY = r"""
import json, sys
sys.modules["mujoco"] = None  # any import of MuJoCo fails from here on
import numpy as np
from dataclasses import replace
from ecmp_viz.control.controller import Controller
from ecmp_viz.control.setup import standing_setup
from ecmp_viz.model.robot import RobotModel
from ecmp_viz.sim.runner import scenario
from ecmp_viz.sim.scene import BAR_CONTACT_POINT, Push, sole_targets
from loaders.reader import LogReader

log, name, push, tau_file = sys.argv[1], sys.argv[2], json.loads(sys.argv[3]), sys.argv[4]
cfg = scenario(name, push=None if push is None else Push(*push))
robot = RobotModel.toro()
hand = BAR_CONTACT_POINT.copy() if cfg.hand_contact else None
ctl = Controller(robot, cfg.controller_config(), standing_setup(robot, sole_targets(cfg.world), hand))
tau_logged = np.load(tau_file)
err = {k: 0.0 for k in ("dcm_desired", "ecmp_desired", "e_nom", "e_ankle", "e_cmd", "tau_c", "vdot", "tau")}
phases = set()
n = 0
wrenches = None
with LogReader(log) as r:
    for f in r:
        cmd, tick = ctl.step(f.state.measurement(wrenches), f.log_time_ns * 1e-9)
        c, b, ref = f.controller, tick.balance, tick.reference
        for key, a, x in (
            ("dcm_desired", ref.dcm_desired, c.dcm_desired_m),
            ("ecmp_desired", ref.ecmp_desired, c.ecmp_desired_m),
            ("e_nom", b.e_nom[:2], c.ecmp_nominal_xy_m),
            ("e_ankle", b.e_ankle_xy, c.ecmp_ankle_xy_m),
            ("e_cmd", b.e_cmd, np.r_[c.ecmp_cmd_xy_m, c.e_z_cmd_m]),
            ("tau_c", b.tau_c_cmd, c.tau_c_cmd_Nm),
            ("vdot", np.array(b.vdot), np.array([c.vdot[k] for k in ("nom", "ankle", "hhv", "cmd")])),
            ("tau", cmd.tau, tau_logged[n]),
        ):
            d = np.abs(np.asarray(a, float) - np.asarray(x, float))
            d = d[np.isfinite(d)]
            err[key] = max(err[key], float(d.max()) if d.size else 0.0)
        phases.add((b.phase, c.phase))
        wrenches = {s.name: s.wrench_N_Nm for s in f.contacts if s.wrench_N_Nm is not None}
        n += 1
loaded = [m for m in sys.modules if m == "mujoco" or m.startswith("mujoco.")]
print(json.dumps({"ticks": n, "err": err, "phases": sorted(map(list, phases)),
                  "mujoco_loaded": [m for m in loaded if sys.modules[m] is not None],
                  "rebuilds": getattr(ctl.law, "rebuilds", None)}))
"""


def _log_run(tmp_path: Path, name: str, push: tuple | None, seconds: float):  # noqa: ANN202
    from ecmp_viz.pipeline.sim_log import write_log
    from ecmp_viz.sim.runner import scenario
    from ecmp_viz.sim.simulation import Simulation
    from ecmp_viz.sim.world import Push

    cfg = scenario(name, push=None if push is None else Push(*push))
    rec = Simulation(cfg).run(seconds)
    log = tmp_path / f"{name}.mcap"
    write_log(rec, log)
    np.save(tmp_path / "tau.npy", rec["tau"])
    return rec, log


def _replay(tmp_path: Path, log: Path, name: str, push: tuple | None) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", REPLAY, str(log), name, json.dumps(push), str(tmp_path / "tau.npy")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize(
    ("name", "push", "seconds"),
    [
        # the recovery law through all three phases of eq. (74) (push moved to 0.1 s)
        ("balance-push", (102.7, 180.0, 0.5, 0.1), 0.5),
        # lift-off at 1.0 s and touchdown (from the logged sole wrench) near 1.7 s
        ("walk-in-place", None, 1.85),
    ],
)
def test_the_controller_replays_a_log_without_mujoco(tmp_path, name, push, seconds):
    rec, log = _log_run(tmp_path, name, push, seconds)
    got = _replay(tmp_path, log, name, push)
    assert got["mujoco_loaded"] == []
    assert got["ticks"] == len(rec["time_ns"])
    err = got["err"]
    for key in ("dcm_desired", "ecmp_desired", "e_nom", "e_ankle", "e_cmd"):
        assert err[key] < TOL_ECMP_M, (key, err)
    assert err["tau_c"] < TOL_TAU_C_NM and err["vdot"] < TOL_VDOT, err
    assert err["tau"] < TOL_TORQUE_NM, err
    # the replay saw the same phases as the log, tick by tick
    assert all(a == b for a, b in got["phases"]), got["phases"]
    if name == "balance-push":
        assert {a for a, _ in got["phases"]} == {"nominal", "ankle_saturated", "hip_height"}
    else:
        assert np.any(rec["in_contact"][:, 0] == 0) and rec["in_contact"][-1, 0] == 1
        assert got["rebuilds"] >= 3  # ankle QP rebuilt at lift-off and touchdown


def test_a_replay_with_a_changed_state_differs(tmp_path):
    """The comparison can fail: replaying against another run's torques is caught."""
    rec, log = _log_run(tmp_path, "balance-push", (102.7, 180.0, 0.5, 0.1), 0.3)
    np.save(tmp_path / "tau.npy", rec["tau"] + 1e-3)
    got = _replay(tmp_path, log, "balance-push", (102.7, 180.0, 0.5, 0.1))
    assert got["err"]["tau"] >= 1e-3 - 1e-9


CONTROL_MODULES = (
    "ecmp_viz.control.controller",
    "ecmp_viz.control.scheduler",
    "ecmp_viz.control.step_adjust",
    "ecmp_viz.control.step_trigger",
    "ecmp_viz.control.law",
    "ecmp_viz.control.setup",
    "ecmp_viz.control.state",
    "ecmp_viz.control.balance_law",
    "ecmp_viz.sim.runner",
    "ecmp_viz.sim.scene",
)


def test_the_controller_does_not_import_mujoco():
    code = (
        "import sys, importlib\n"
        "sys.modules['mujoco'] = None\n"
        f"for m in {CONTROL_MODULES!r}: importlib.import_module(m)\n"
        "import ecmp_viz.sim.runner as r\n"
        "try:\n    r.Simulation\nexcept ImportError:\n    print('lazy ok')\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "lazy ok"  # the loop itself does need MuJoCo


def test_state_types_are_frozen():
    from dataclasses import FrozenInstanceError

    from ecmp_viz.control.state import GaitTick

    g = GaitTick()
    with pytest.raises(FrozenInstanceError):
        g.step_phase = "step_adjusting"  # type: ignore[misc]
    assert replace(g, step_phase="step_adjusting").step_phase == "step_adjusting"
