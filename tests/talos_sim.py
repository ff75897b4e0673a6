"""Talos (example-robot-data) in MuJoCo for the tests: the model, a pushed rollout, its log.

The simulation follows tests/test_import_rollout.py (Talos from
example-robot-data, PD stand, a push on the base, contact forces summed per
foot from MuJoCo's contacts); the rollout is then imported with our importer,
so the viewer sees exactly what a user's imported log holds.
"""

from __future__ import annotations

import re
import sysconfig
from pathlib import Path

import numpy as np

TALOS_DIR = (
    Path(sysconfig.get_paths()["purelib"])
    / "cmeel.prefix/share/example-robot-data/robots/talos_data/robots"
)
TALOS = TALOS_DIR / "talos_reduced_box.urdf"
FEET = {"left_foot": {"frame": "leg_left_6_link"}, "right_foot": {"frame": "leg_right_6_link"}}
DT = 0.002


def talos_mujoco_model(mujoco):
    """Talos's URDF as a MuJoCo model: boxes for feet, free base, PD position actuators."""
    txt = TALOS.read_text()
    txt = re.sub(r"<!--.*?-->", "", txt, flags=re.S)
    txt = re.sub(r"<visual>.*?</visual>", "", txt, flags=re.S)
    txt = re.sub(r"<collision>(?:(?!</collision>).)*<mesh.*?</collision>", "", txt, flags=re.S)
    txt = re.sub(r"<(gazebo|transmission).*?</\1>", "", txt, flags=re.S)
    txt = txt.replace(
        "</robot>", '<mujoco><compiler discardvisual="true" fusestatic="false"/></mujoco></robot>'
    )
    spec = mujoco.MjSpec.from_string(txt)
    spec.worldbody.first_body().add_freejoint()
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[5, 5, 0.1])
    for j in spec.joints:
        if j.type != mujoco.mjtJoint.mjJNT_FREE:
            spec.add_actuator(
                trntype=mujoco.mjtTrn.mjTRN_JOINT,
                target=j.name,
                gainprm=[800] + [0] * 9,
                biasprm=[0, -800, -40] + [0] * 7,
                biastype=mujoco.mjtBias.mjBIAS_AFFINE,
            )
    m = spec.compile()
    m.opt.timestep = DT
    return m


def talos_standing(mujoco, drop_m: float = 0.0005):
    """(model, data, foot body ids, base body id): Talos with its lowest sole ``drop_m`` up."""
    m = talos_mujoco_model(mujoco)
    d = mujoco.MjData(m)
    feet = [m.body("leg_left_6_link").id, m.body("leg_right_6_link").id]
    base = m.body("base_link").id
    d.qpos[2] = 1.2
    mujoco.mj_forward(m, d)
    zmin = min(
        d.geom_xpos[g][2] - m.geom_size[g][2] for g in range(m.ngeom) if m.geom_bodyid[g] in feet
    )
    d.qpos[2] -= zmin - drop_m
    mujoco.mj_forward(m, d)
    return m, d, feet, base


def talos_rollout_npz(out: Path, steps: int, push_N: float, push: slice) -> Path:
    """Simulate Talos standing and pushed along +x; write the rollout ``.npz``."""
    import mujoco

    m, d, feet, base = talos_standing(mujoco)
    boxes = []  # the sole of each foot: its largest-footprint collision box (as the importer)
    for b in feet:
        gs = [g for g in range(m.ngeom) if m.geom_bodyid[g] == b and m.geom_type[g] == 6]
        boxes.append(max(gs, key=lambda g: m.geom_size[g][0] * m.geom_size[g][1]))
    qpos, qvel, forces, pushes = [], [], [], []
    for k in range(steps):
        f_push = np.array([push_N, 0.0, 0.0]) if push.start <= k < push.stop else np.zeros(3)
        d.xfrc_applied[base, :3] = f_push
        mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        f = np.zeros((2, 6))
        for c in range(d.ncon):
            con = d.contact[c]
            fl = np.zeros(6)
            mujoco.mj_contactForce(m, d, c, fl)
            fw = con.frame.reshape(3, 3).T @ fl[:3]
            for j, b in enumerate(feet):
                sgn = int(m.geom_bodyid[con.geom2] == b) - int(m.geom_bodyid[con.geom1] == b)
                if sgn:  # world force and torque about the sole centre (SCHEMA.md)
                    g = boxes[j]
                    sole = d.geom_xpos[g] + d.geom_xmat[g].reshape(3, 3) @ [
                        0,
                        0,
                        -m.geom_size[g][2],
                    ]
                    f[j, :3] += sgn * fw
                    f[j, 3:] += sgn * np.cross(con.pos - sole, fw)
        qpos.append(d.qpos.copy())
        qvel.append(d.qvel.copy())
        forces.append(f)
        pushes.append(f_push)
    np.savez(
        out,
        qpos=np.array(qpos),
        qvel=np.array(qvel),
        time_s=DT * np.arange(1, steps + 1),
        joint_names=np.array([m.joint(i).name for i in range(1, m.njnt)]),
        contact_forces=np.array(forces),
        contact_names=np.array(["left_foot", "right_foot"]),
        push_force_N=np.array(pushes),
        policy=np.array("pd-stand"),
    )
    return out


def talos_log(out_dir: Path, steps: int = 250, push_N: float = 120.0) -> Path:
    """An imported Talos rollout log (``talos.mcap`` in ``out_dir``)."""
    from loaders.rollout import import_rollout

    src = talos_rollout_npz(out_dir / "talos.npz", steps, push_N, slice(60, 110))
    return import_rollout(src, TALOS, out_dir / "talos.mcap", feet=FEET)


# ---------------------------------------------------------------------------
# The examples/talos_rollouts.py falls as ROS 2 bags, the way a robot stack records them.

#: Ankle F/T sensor frames: the URDF's ``leg_*_6_joint`` carries the F/T (its Gazebo
#: ``provideFeedback``): the wrench through that joint, in the child link's frame at
#: its origin, i.e. 0.107 m above the sole (``*_sole_link``) and 0.11 m above the box's
#: bottom face.
FT_FRAMES = {"left_foot": "leg_left_6_link", "right_foot": "leg_right_6_link"}
FT_TOPICS = {"left_foot": "/left_ankle_ft", "right_foot": "/right_ankle_ft"}
#: Bag clock at the rollout's t = 0 [ns] (a wall-clock epoch, as ``ros2 bag record``).
BAG_T0_NS = 1_734_000_000_000_000_000


def talos_rollouts():
    """``examples/talos_rollouts.py`` as a module (one instance per interpreter)."""
    import importlib.util
    import sys

    name = "talos_rollouts"
    if name not in sys.modules:
        path = Path(__file__).resolve().parents[1] / "examples" / "talos_rollouts.py"
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
    return sys.modules[name]


class _AnkleFT:
    """Stands in for the ``mujoco`` module inside talos_rollouts.simulate: after every
    ``mj_step`` it records what a MuJoCo force + torque sensor pair on a site at each
    ankle F/T frame reads (``cfrc_int`` of the foot body, mj_rnePostConstraint, for
    the state the step started from), at the physics rate.

    The reading is the wrench the foot (child) exerts on the ankle (parent) —
    MuJoCo's sensor convention, f_z > 0 when standing — in the link frame, torque
    about the link origin; it contains the foot's own weight and inertia (1.59 kg
    below the sensor), as a real ankle sensor's does."""

    def __init__(self, mj):
        self._mj = mj
        self._ids: tuple[np.ndarray, np.ndarray] | None = None
        self.raw: list[np.ndarray] = []  # per step: cfrc_int, reference, xpos, xmat rows

    def __getattr__(self, name):
        return getattr(self._mj, name)

    def mj_step(self, m, d):
        mj = self._mj
        if self._ids is None:
            b = np.array([m.body(link).id for link in FT_FRAMES.values()])
            self._ids = b, m.body_rootid[b]
        b, root = self._ids
        v0 = d.qvel.copy()
        mj.mj_step(m, d)  # forward on (q0, v0), then integration (xpos etc. stay at q0)
        v1 = d.qvel.copy()
        d.qvel[:] = v0
        mj.mj_rnePostConstraint(m, d)
        d.qvel[:] = v1
        self.raw.append(np.hstack([d.cfrc_int[b], d.subtree_com[root], d.xpos[b], d.xmat[b]]))

    def readings(self, last: int) -> np.ndarray:
        """(K, feet, 6) force, torque of the last ``last`` steps, in the F/T frames."""
        x = np.array(self.raw[-last:])
        tau, f = x[..., 0:3], x[..., 3:6]  # parent on foot, about the root's subtree CoM
        ref, p, R = x[..., 6:9], x[..., 9:12], x[..., 12:21].reshape(x.shape[:2] + (3, 3))
        tau_site = tau - np.cross(p - ref, f)
        # foot on ankle, in the link frame (R^T v)
        return -np.concatenate(
            [np.einsum("kjab,kja->kjb", R, f), np.einsum("kjab,kja->kjb", R, tau_site)], axis=-1
        )


def simulate_with_ankle_ft(case):
    """(Rollout, (K, 2, 6) ankle F/T at every physics step from t = 0): one simulation."""
    gen = talos_rollouts()
    rec = _AnkleFT(gen.mujoco)
    gen.mujoco = rec
    try:
        r = gen.simulate(case)
    finally:
        gen.mujoco = rec._mj
    return r, rec.readings(int(round(case.duration_s / gen.DT)))


def write_fall_bag(
    rollout,
    ft: np.ndarray,
    path: Path,
    *,
    storage: str = "mcap",
    base: str = "odom",
    base_every: int = 1,
    jitter_ns: int = 200_000,
    seed: int = 0,
    ft_start_s: float = 0.0,
    ft_stop_s: float = np.inf,
    ft_clock_offset_ns: int = 0,
    ft_jitter_ns: int | None = None,
    base_stop_s: float = np.inf,
    ft_signal=None,
    ft_gaps_s: tuple[tuple[float, float], ...] = (),
    base_gaps_s: tuple[tuple[float, float], ...] = (),
) -> Path:
    """Write a simulated fall as a rosbag2 (the ``rosbags`` writer, CDR, Humble types).

    * ``/joint_states`` (sensor_msgs/JointState) at the rollout's 500 Hz, joints in
      alphabetical order (not the model's), header stamps jittered by ±``jitter_ns``;
    * ``/left_ankle_ft``, ``/right_ankle_ft`` (geometry_msgs/WrenchStamped) at the
      physics' 1 kHz, ``frame_id`` = the F/T link, jittered by ±``jitter_ns``/2;
    * the base: ``/odom`` (nav_msgs/Odometry, twist in the base frame) or ``/tf``
      (odom -> base_link) at 500/``base_every`` Hz, jittered;
    * each message logged 0.2-1.5 ms after its stamp (transport delay), in log order.

    ``ft_start_s``, ``ft_stop_s``: the F/T driver runs only then (``base_stop_s``: the
    state estimator stops then); ``ft_clock_offset_ns``:
    the F/T stamps are on another clock, that much ahead (e.g. -BAG_T0_NS: a sensor
    clock from 0). ``ft_jitter_ns``: the F/T stamps' jitter (default ``jitter_ns``/2);
    ``ft_signal(t_s) -> (K, 6)``: write that function of each F/T stamp (relative to
    t = 0) instead of ``ft``, on both feet. ``ft_gaps_s``, ``base_gaps_s``: (start, stop)
    intervals [s] in which the F/T driver (both feet) / the base topic stalls: no
    message stamped strictly inside.
    """

    def stalled(t_ns: int, gaps) -> bool:
        return any(a * 1e9 < t_ns < b * 1e9 for a, b in gaps)

    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    M = ts.types
    rng = np.random.default_rng(seed)
    a = rollout.arrays
    t_js = np.round(a["time_s"] * 1e9).astype(np.int64)
    names = [str(n) for n in a["joint_names"]]
    order = sorted(range(len(names)), key=lambda i: names[i])
    V3, Q4 = M["geometry_msgs/msg/Vector3"], M["geometry_msgs/msg/Quaternion"]

    def header(t_ns: int, frame: str):
        s = BAG_T0_NS + int(t_ns)
        st = M["builtin_interfaces/msg/Time"](sec=s // 10**9, nanosec=s % 10**9)
        return M["std_msgs/msg/Header"](stamp=st, frame_id=frame), s

    def jit(n: int, amp: int) -> np.ndarray:
        return rng.integers(-amp, amp + 1, n)

    out: list[tuple[int, str, object]] = []
    for k, tj in zip(range(len(t_js)), t_js + jit(len(t_js), jitter_ns)):
        h, s = header(tj, "")
        msg = M["sensor_msgs/msg/JointState"](
            header=h,
            name=[names[i] for i in order],
            position=a["qpos"][k, 7:][order],
            velocity=a["qvel"][k, 6:][order],
            effort=np.zeros(0),
        )
        out.append((s, "/joint_states", msg))
    dt_ft = int(round((a["time_s"][1] - a["time_s"][0]) * 1e9 / 2))
    t_ft = dt_ft * np.arange(len(ft)) + jit(
        len(ft), jitter_ns // 2 if ft_jitter_ns is None else ft_jitter_ns
    )
    if ft_signal is not None:
        ft = np.repeat(np.asarray(ft_signal(t_ft * 1e-9))[:, None, :], len(FT_TOPICS), axis=1)
    for j, (foot, topic) in enumerate(FT_TOPICS.items()):
        for k, tf in enumerate(t_ft):
            if not ft_start_s * 1e9 <= tf <= ft_stop_s * 1e9 or stalled(tf, ft_gaps_s):
                continue
            h, s = header(tf + ft_clock_offset_ns, FT_FRAMES[foot])
            w = M["geometry_msgs/msg/Wrench"](force=V3(*ft[k, j, :3]), torque=V3(*ft[k, j, 3:]))
            msg = M["geometry_msgs/msg/WrenchStamped"](header=h, wrench=w)
            out.append((s - ft_clock_offset_ns, topic, msg))  # logged on the recorder's clock
    kb = np.arange(0, len(t_js), base_every)
    kb = kb[a["time_s"][kb] <= base_stop_s]
    for k, tb in zip(kb, t_js[kb] + jit(len(kb), jitter_ns)):
        if stalled(tb, base_gaps_s):
            continue
        p, qw = a["qpos"][k, :3], a["qpos"][k, 3:7]
        q = Q4(x=qw[1], y=qw[2], z=qw[3], w=qw[0])
        if base == "odom":
            from ecmp_viz.spatial import matrix_from_quat_wxyz

            R = matrix_from_quat_wxyz(qw)
            v_base = R.T @ a["qvel"][k, :3]  # MuJoCo: world linear, body angular velocity
            h, s = header(tb, "odom")
            pose = M["geometry_msgs/msg/Pose"](
                position=M["geometry_msgs/msg/Point"](*p), orientation=q
            )
            tw = M["geometry_msgs/msg/Twist"](linear=V3(*v_base), angular=V3(*a["qvel"][k, 3:6]))
            msg = M["nav_msgs/msg/Odometry"](
                header=h,
                child_frame_id="base_link",
                pose=M["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
                twist=M["geometry_msgs/msg/TwistWithCovariance"](twist=tw, covariance=np.zeros(36)),
            )
            out.append((s, "/odom", msg))
        else:
            h, s = header(tb, "odom")
            tr = M["geometry_msgs/msg/TransformStamped"](
                header=h,
                child_frame_id="base_link",
                transform=M["geometry_msgs/msg/Transform"](translation=V3(*p), rotation=q),
            )
            out.append((s, "/tf", M["tf2_msgs/msg/TFMessage"](transforms=[tr])))
    delay = rng.integers(200_000, 1_500_000, len(out))
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        conns: dict[str, object] = {}
        for i in np.argsort([s for s, _, _ in out] + delay, kind="stable"):
            s, topic, msg = out[i]
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msg.__msgtype__, typestore=ts)
            w.write(conns[topic], int(s + delay[i]), ts.serialize_cdr(msg, msg.__msgtype__))
    return path


def fall_bag_mapping(path: Path, mu: float, base: str = "odom") -> Path:
    """The mapping TOML a user writes for these bags (README, "import-ros2")."""
    base_rows = (
        'odometry = "/odom"\n'
        if base == "odom"
        else 'tf = "/tf"\n[tf]\nparent = "odom"\nchild = "base_link"\n'
    )
    feet = "".join(
        f'[feet.{foot}]\nframe = "{FT_FRAMES[foot]}"\nwrench_topic = "{topic}"\nmu = {mu!r}\n'
        for foot, topic in FT_TOPICS.items()
    )
    path.write_text(
        f'[robot]\nmodel = "{TALOS}"\n[topics]\njoint_states = "/joint_states"\n{base_rows}{feet}'
    )
    return path


#: How far the log's fall time may lie outside the physics' fall interval [s].
FALL_TOL_S = 0.05


def first_onset(onsets: dict) -> float | None:
    """The earliest of per-contact onset times (None where a contact has none)."""
    ts = [t for t in onsets.values() if t is not None]
    return min(ts) if ts else None


def assert_fall_time(a: dict, tr) -> None:
    """The autopsy's fall time lies in the physics' fall [under way, impact] ± FALL_TOL_S."""
    lo, hi = tr.falling_from_s() - FALL_TOL_S, tr.fall_time_s + FALL_TOL_S
    assert a["fall_time_s"] is not None and lo <= a["fall_time_s"] <= hi, (
        f"fall_time_s {a['fall_time_s']} outside the physics' fall [{lo:.3f}, {hi:.3f}] s "
        f"(under way from {tr.falling_from_s():.3f}, impact {tr.fall_time_s:.3f})"
    )
