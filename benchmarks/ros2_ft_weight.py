"""Accuracy (not speed): the ROS 2 importer's ankle F/T wrench against MuJoCo's contacts.

Simulates Talos cases of ``examples/talos_rollouts.py`` with MuJoCo ankle F/T
sensors at 1 kHz (``tests/talos_sim.py``), writes each as a rosbag2 (``rosbags``
writer), imports it with ``import-ros2`` with and without
``options.remove_weight_below``, and prints per foot the error of the imported
world force against MuJoCo's sole-floor contact force at the 500 Hz ticks where
that foot carries > 20 N: median and max |Δf|, and mean Δf_z. A third row adds
the foot's inertial force m·a (its CoM's acceleration from the log's kinematics,
central differences at 500 Hz), which the importer does not remove, to say
whether it matters at these rates.

    python benchmarks/ros2_ft_weight.py [--cases quiet tip_forward slide]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]  # this tree's code, then the test harness

import talos_sim as S  # noqa: E402

DURATION_S = {"quiet": 1.0, "tip_forward": 2.2, "slide": 2.0, "tip_sideways": 1.75}


def imported(log: Path) -> tuple[np.ndarray, np.ndarray, list]:
    """(T, 2, 6) world wrenches about the sole centres, and the states, of a log."""
    from loaders.reader import LogReader

    ws, states = [], []
    with LogReader(log) as rd:
        for fr in rd:
            by = {c.name: c for c in fr.contacts}
            ws.append([np.asarray(by[f].wrench_N_Nm, float) for f in S.FT_TOPICS])
            states.append(fr.state)
    return np.array(ws), np.array([fr.log_time_ns for fr in LogReader(log)]), states


def foot_accel(states, t_s: np.ndarray) -> np.ndarray:
    """(T, 2, 3) acceleration of each foot's CoM (the links below the F/T), world."""
    from loaders._robot import RobotModel

    r = RobotModel(S.TALOS)
    fids = [r.frame_id(f, "x") for f in S.FT_FRAMES.values()]
    c = np.zeros((len(states), 2, 3))
    for k, st in enumerate(states):
        q = r.configuration(st.base_position_m, st.base_quat_wxyz, st.joint_positions)
        r.centroidal(q, np.zeros(r.model.nv))
        c[k] = [r.com_below(f) for f in fids]
    return np.gradient(np.gradient(c, t_s, axis=0), t_s, axis=0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", nargs="+", default=["quiet", "tip_forward", "slide"])
    args = ap.parse_args()
    from loaders.ros2 import import_ros2_bag

    gen = S.talos_rollouts()
    root = Path(tempfile.mkdtemp(prefix="ros2ft_"))
    print(
        f"{'case':12s} {'foot':10s} {'variant':22s} {'med|df|':>8s} {'p95':>8s} {'max|df|':>8s} "
        f"{'mean dfz':>9s}  [N]"
    )
    for name in args.cases:
        case = dataclasses.replace(gen.CASES[name], duration_s=DURATION_S[name])
        r, ft = S.simulate_with_ankle_ft(case)
        bag = S.write_fall_bag(r, ft, root / f"{name}_bag", seed=len(name))
        truth = r.arrays["contact_forces"]
        out = {}
        for flag in ("true", "false"):
            mp = S.fall_bag_mapping(root / f"{name}_{flag}.toml", r.case.mu)
            mp.write_text(mp.read_text() + f"[options]\nremove_weight_below = {flag}\n")
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                out[flag] = imported(import_ros2_bag(bag, mp, root / f"{name}_{flag}.mcap"))
        w_on, t_ns, states = out["true"]
        m = gen.build_model()
        masses = [m.body_subtreemass[m.body(b).id] for b in S.FT_FRAMES.values()]
        n = min(len(truth), len(w_on))
        acc = foot_accel(states[:n], (t_ns[:n] - t_ns[0]) * 1e-9)  # the bag's stamps
        acc_true_t = foot_accel(states[:n], r.arrays["time_s"][:n])  # the physics' instants
        for j, foot in enumerate(S.FT_TOPICS):
            on = truth[:n, j, 2] > 20.0
            for label, w in (("as given (old)", out["false"][0]), ("weight removed (new)", w_on)):
                e = np.linalg.norm((w[:n, j, 3:] - truth[:n, j, 3:])[on], axis=1)
                print(
                    f"{name:12s} {foot:10s} {label:22s} torque about the sole: median "
                    f"{np.median(e):.3f}, p95 {np.percentile(e, 95):.3f}, max {e.max():.3f} N·m"
                )
            rows = {
                "as given (old)": out["false"][0][:n, j, :3],
                "weight removed (new)": w_on[:n, j, :3],
                "+ m*a (stamps)": w_on[:n, j, :3] + masses[j] * acc[:, j],
                "+ m*a (exact times)": w_on[:n, j, :3] + masses[j] * acc_true_t[:, j],
            }
            for label, f in rows.items():
                d = (f - truth[:n, j, :3])[on]
                e = np.linalg.norm(d, axis=1)
                print(
                    f"{name:12s} {foot:10s} {label:22s} {np.median(e):8.2f} {np.percentile(e, 95):8.2f} {e.max():8.2f} "
                    f"{d[:, 2].mean():9.2f}"
                )


if __name__ == "__main__":
    main()
