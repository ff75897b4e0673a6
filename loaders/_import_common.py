"""What every importer shares: kinematics -> centroidal quantities -> our log.

Given base poses and joint angles over time (any robot), the robot model
supplies CoM, CoM velocity and angular momentum; τ_c = dL/dt and the CoM
acceleration come from central differences; the DCM is ξ = x + b ẋ with
b = sqrt(Δz / g) (paper eq. 14). Contacts are the feet: sole rectangles from
the URDF's collision boxes (or given sizes), active from the measured force,
or from sole height and speed when there is no force.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ecmp_viz.control.dcm import force_from_acceleration
from ecmp_viz.spatial import GRAVITY_MPS2, matrix_from_quat_wxyz, quat_wxyz_from_matrix
from loaders import _toml as T
from loaders._robot import RobotModel
from loaders.errors import ImporterWarning, MappingError
from loaders.schema import ContactSpec, LogMeta
from loaders.writer import LogWriter

#: Keys of one ``[feet.<name>]`` entry (both importers).
FOOT_KEYS = {
    "frame": T.string,
    "half_length_x_m": T.positive,
    "half_length_y_m": T.positive,
    "offset_m": T.vector3,
    "mu": T.nonnegative,
}
#: ``[joints]``: ``rename = {log_name = "model_name"}``.
JOINTS_SCHEMA = {"rename": T.table_of(T.string)}
#: ``[options]`` of both importers (``quaternion_order`` is read by rollouts only).
OPTIONS_SCHEMA = {
    "delta_z_m": T.positive,
    "force_threshold_N": T.nonnegative,
    "force_scale": T.number,
    "quaternion_order": T.one_of("wxyz", "xyzw"),
}
#: Σ f_z / m(g + a_z) outside [1 − tol, 1 + tol] is reported (:func:`check_force_convention`).
FORCE_RATIO_TOL = 0.15


def load_robot(path: str | Path, source: str | Path | None = None) -> Any:
    """The robot's kinematics: pinocchio, or MuJoCo for MJCF that pinocchio cannot represent.

    A URDF is read by pinocchio. An MJCF is read by pinocchio only when its
    joints come out one to one (same names, one degree of freedom each) with
    the same total mass as MuJoCo compiles; otherwise (several hinges in one
    body, which pinocchio merges into a composite joint; ball joints;
    inertia from geoms) MuJoCo computes CoM and momentum
    (:class:`loaders.mjcf_kinematics.MujocoKinematics`).
    """
    p = Path(path)
    if p.suffix.lower() == ".urdf":
        return RobotModel(p, source=source)
    from loaders.mjcf_kinematics import MujocoKinematics

    mj = MujocoKinematics(p, source=source)
    try:
        pin_model = RobotModel(p, source=source)
    except MappingError:
        return mj
    faithful = (
        pin_model.joint_names == mj.joint_names
        and all(n == 1 for n in pin_model._nq)
        and abs(pin_model.mass_kg - mj.mass_kg) <= 1e-6 * mj.mass_kg
    )
    if faithful:
        pin_model.mjcf_soles = mj  # the geoms (soles) as MuJoCo compiles them
    return pin_model if faithful else mj


@dataclass(frozen=True)
class Foot:
    """One foot of an imported robot.

    Attributes:
        name: contact name in the log (e.g. ``"left_foot"``).
        frame_id: pinocchio frame the sole is attached to.
        p_frame_sole: sole centre in that frame [m].
        R_frame_sole: sole orientation in that frame (z = contact normal).
        half_length_x_m, half_length_y_m: rectangle half sizes [m].
        mu: friction coefficient.
    """

    name: str
    frame_id: int
    p_frame_sole: np.ndarray
    R_frame_sole: np.ndarray
    half_length_x_m: float
    half_length_y_m: float
    mu: float


def make_feet(
    robot: RobotModel,
    feet: Mapping[str, Mapping[str, Any]],
    source: str | Path,
    field: str = "feet",
    schema: Mapping[str, Any] | None = None,
) -> list[Foot]:
    """Build the feet from ``{name: {"frame": link, "half_length_x_m"?, ...}}``.

    Every key and type is checked (:data:`FOOT_KEYS`). Without sizes, the
    model gives the sole (``robot.foot_sole``): the largest collision box of a
    URDF link, else the rectangle inscribed in its collision spheres' lowest
    points (G1); the lowest collision geom of an MJCF body (box, sphere, capsule;
    several spheres at that level: their inscribed rectangle).

    Raises:
        MappingError: unknown key or frame, a non-numeric size, or no size and
            no collision geometry.
    """
    feet = T.check(feet, {"*": schema or FOOT_KEYS}, source, field + ".")
    out = []
    for name, spec in feet.items():
        frame = spec.get("frame")
        if frame is None:
            raise MappingError(source, f"{field}.{name}.frame", "missing (a link or frame name)")
        fid = robot.frame_id(frame, f"{field}.{name}.frame")
        hx, hy = spec.get("half_length_x_m"), spec.get("half_length_y_m")
        p = np.asarray(spec.get("offset_m", (0.0, 0.0, 0.0)), dtype=float)
        R = np.eye(3)
        if hx is None or hy is None:
            box = robot.foot_sole(frame)
            if box is None:
                raise MappingError(
                    source,
                    f"{field}.{name}",
                    f"no half_length_x_m/half_length_y_m and link {frame!r} has no collision "
                    "box or sphere to take them from (meshes are not used): give the sizes "
                    "(and offset_m)",
                )
            hx, hy, p, R = (
                box.half_length_x_m,
                box.half_length_y_m,
                box.p_link_sole,
                box.R_link_sole,
            )
        out.append(Foot(name, fid, p, R, float(hx), float(hy), float(spec.get("mu", 0.7))))
    return out


def check_force_convention(
    total_force_N: np.ndarray, com_acc_mps2: np.ndarray, mass_kg: float, source: str | Path
) -> float | None:
    """Hold the measured contact forces against the momentum balance Σf = m(a − g) (eq. 10).

    Uses the frames where m(g + a_z) > mg/2 (not in flight) and the median of
    Σf_z / m(g + a_z) there, robust to pushes and impacts. Warns
    (:class:`ImporterWarning`) when the forces look negated or scaled.

    Returns:
        the ratio, or None when too few frames carry weight.
    """
    need = force_from_acceleration(com_acc_mps2, mass_kg)[:, 2]
    fz = total_force_N[:, 2]
    sel = np.isfinite(need) & np.isfinite(fz) & (need > 0.5 * mass_kg * GRAVITY_MPS2)
    if sel.sum() < max(5, 0.2 * len(need)):
        return None
    k = float(np.median(fz[sel] / need[sel]))
    import warnings

    if k < -0.5:
        warnings.warn(
            f"{source}: contact forces look negated: Σf_z ≈ {k:.2f}·m(g + a_z) over "
            f"{int(sel.sum())} frames; set options.force_scale = -1 (or fix the sensor sign)",
            ImporterWarning,
            stacklevel=3,
        )
    elif abs(k) < 0.05:
        warnings.warn(
            f"{source}: contact forces look zero: Σf_z ≈ {k:.2g}·m(g + a_z) over "
            f"{int(sel.sum())} frames while the robot does not fall (wrong topic or channel?)",
            ImporterWarning,
            stacklevel=3,
        )
    elif abs(k - 1.0) > FORCE_RATIO_TOL:
        warnings.warn(
            f"{source}: contact forces look scaled by {k:.3g}: Σf_z ≈ {k:.3g}·m(g + a_z) over "
            f"{int(sel.sum())} frames (wrong units, or feet missing from the mapping?); "
            f"options.force_scale = {1 / k:.4g} would undo it",
            ImporterWarning,
            stacklevel=3,
        )
    return k


def remove_gravity_below(
    robot: Any, fid: int, p_sensor: np.ndarray, f_world: np.ndarray, tau_world: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The contact wrench from a sensor wrench that also carries the links below it.

    A sensor at frame ``fid`` (e.g. an ankle F/T) reads the wrench of the links below
    it (the foot) on the rest of the robot; for a static foot that is the contact
    wrench plus the foot's weight m·g at its CoM c (Newton-Euler of the foot, the
    momentum balance of eq. 10 applied to one body): f_c = f − m g,
    τ_c = τ − (c − p) × m g, torques about the sensor origin p. m and c come from
    the model (``robot.mass_below`` / ``com_below``, after the tick's kinematics);
    a frame with no mass below it is returned unchanged. The foot's inertia
    (m·a, its angular momentum rate) is not removed.

    Args:
        f_world, tau_world: the sensor wrench in world coordinates, torque about p [m].
    """
    mass = robot.mass_below(fid)
    if mass <= 0:
        return f_world, tau_world
    fg = np.array([0.0, 0.0, -GRAVITY_MPS2 * mass])
    return f_world - fg, tau_world - np.cross(robot.com_below(fid) - p_sensor, fg)


def _as6(w: np.ndarray) -> np.ndarray:
    return w if w.shape[1] == 6 else np.concatenate([w, np.zeros((len(w), 3))], axis=1)


def _diff(x: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    return np.gradient(x, t_s, axis=0) if len(t_s) > 1 else np.zeros_like(x)


def angular_velocity_world(q_wxyz: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """World-frame angular velocity from a quaternion trajectory (w first)."""
    q = np.asarray(q_wxyz, dtype=float).copy()
    q[1:][np.sum(q[1:] * q[:-1], axis=1) < 0] *= -1  # same hemisphere
    dq = _diff(q, t_s)
    w, v = q[:, :1], q[:, 1:]
    dw, dv = dq[:, :1], dq[:, 1:]
    # ω = 2 vec(q̇ ⊗ q*) = 2 (w dv − dw v + v × dv)   (world frame, q = (w, v))
    return 2 * (w * dv - dw * v + np.cross(v, dv))


def write_imported_log(
    out: str | Path,
    robot: RobotModel,
    feet: Sequence[Foot],
    times_ns: np.ndarray,
    p_base: np.ndarray,
    q_base_wxyz: np.ndarray,
    qj: np.ndarray,
    *,
    v_base_world: np.ndarray | None = None,
    w_base_world: np.ndarray | None = None,
    dqj: np.ndarray | None = None,
    wrenches: Mapping[str, np.ndarray] | None = None,
    wrench_frames: Mapping[str, int] | None = None,
    remove_weight_below: Collection[str] = (),
    push_force_N: np.ndarray | None = None,
    push_point_m: np.ndarray | None = None,
    delta_z_m: float | None = None,
    force_threshold_N: float | None = None,
    force_scale: float = 1.0,
    height_threshold_m: float = 0.01,
    speed_threshold_mps: float = 0.1,
    source: str = "import",
    tags: Mapping[str, Any] | None = None,
    embed_model: bool = True,
    source_path: str | Path | None = None,
) -> Path:
    """Compute centroidal quantities and contacts, and write our log format.

    Args:
        times_ns: (T,) strictly increasing tick times [ns].
        p_base, q_base_wxyz: (T, 3), (T, 4) floating base pose, world.
        qj, dqj: (T, n) joints in ``robot.joint_names`` order (dqj by differences if None).
        v_base_world, w_base_world: (T, 3) base velocities, world (differences if None).
        wrenches: foot name -> (T, 6) world wrench about the sole centre (or (T, 3) force);
            a non-finite row: not measured at that tick (contact from kinematics).
        wrench_frames: foot name -> pinocchio frame id: that foot's wrench is given in
            this frame (coordinates and reference point) instead; it is transformed.
        remove_weight_below: feet (of ``wrench_frames``) whose sensor also carries the
            links below its frame (an ankle F/T carries the foot): their gravity wrench,
            from the model and the kinematics of each tick, is removed to give the
            contact wrench (:func:`remove_gravity_below`).
        push_force_N, push_point_m: (T, 3) external push, if known.
        delta_z_m: DCM Δz [m]; default the mean CoM height above the soles at t0.
        force_threshold_N: a foot is active above this normal force (default 5 % of mg).
        force_scale: factor applied to the measured wrenches (-1 flips a sensor sign);
            the result is checked against the momentum balance
            (:func:`check_force_convention`).

    Returns:
        the output path.
    """
    T = len(times_ns)
    t_s = (np.asarray(times_ns, dtype=np.int64) - int(times_ns[0])) * 1e-9
    dqj = _diff(qj, t_s) if dqj is None else dqj
    v_base_world = _diff(p_base, t_s) if v_base_world is None else v_base_world
    w_base_world = (
        angular_velocity_world(q_base_wxyz, t_s) if w_base_world is None else w_base_world
    )
    com = np.zeros((T, 3))
    vcom = np.zeros((T, 3))
    L = np.zeros((T, 3))
    sole_p = np.zeros((T, len(feet), 3))
    sole_R = np.zeros((T, len(feet), 3, 3))
    wrench_frames = dict(wrench_frames or {})
    world_wrenches = {
        k: float(force_scale) * np.array(v, dtype=float) for k, v in (wrenches or {}).items()
    }
    for k_ in wrench_frames:
        if k_ in world_wrenches:
            world_wrenches[k_] = _as6(world_wrenches[k_])
    for k in range(T):
        R = matrix_from_quat_wxyz(q_base_wxyz[k])
        q = robot.configuration(p_base[k], q_base_wxyz[k], qj[k])
        v = robot.velocity(R, v_base_world[k], w_base_world[k], dqj[k])
        com[k], vcom[k], L[k] = robot.centroidal(q, v)
        for j, f in enumerate(feet):
            p, Rf = robot.frame_pose(f.frame_id)
            sole_p[k, j] = p + Rf @ f.p_frame_sole
            sole_R[k, j] = Rf @ f.R_frame_sole
            if f.name in wrench_frames and f.name in world_wrenches:
                fid = wrench_frames[f.name]
                ps, Rs = robot.frame_pose(fid)
                wr = world_wrenches[f.name][k]
                fw = Rs @ wr[:3]
                tw = Rs @ wr[3:6]
                if f.name in remove_weight_below:
                    fw, tw = remove_gravity_below(robot, fid, ps, fw, tw)
                tw = tw + np.cross(ps - sole_p[k, j], fw)
                world_wrenches[f.name][k] = np.concatenate([fw, tw])
    tau_c = _diff(L, t_s)
    acc = _diff(vcom, t_s)
    if world_wrenches and all(f.name in world_wrenches for f in feet):
        total = sum(_as6(world_wrenches[f.name])[:, :3] for f in feet)
        check_force_convention(np.asarray(total), acc, robot.mass_kg, source_path or source)
    if delta_z_m is None:
        delta_z_m = float(com[0, 2] - sole_p[0, :, 2].mean()) if feet else float(com[0, 2])
        field = "Δz from the CoM height above the soles at t0"
    else:
        field = "delta_z_m (--delta-z / options.delta_z_m)"
    if not (math.isfinite(delta_z_m) and delta_z_m > 0):
        raise MappingError(
            source_path or source, field, f"must be a positive finite height [m], got {delta_z_m}"
        )
    b = math.sqrt(delta_z_m / GRAVITY_MPS2)
    dcm = com + b * vcom
    weight = robot.mass_kg * GRAVITY_MPS2
    f_thr = 0.05 * weight if force_threshold_N is None else force_threshold_N
    sole_v = _diff(sole_p, t_s) if T > 1 else np.zeros_like(sole_p)
    ground = sole_p[..., 2].min()
    meta = LogMeta(
        robot_name=robot.path.stem,
        joint_names=robot.joint_names,
        mass_kg=robot.mass_kg,
        delta_z_m=delta_z_m,
        model_format=robot.format,
        model_path=str(robot.path),
        model_xml=robot.path.read_text() if embed_model else None,
        contacts=tuple(
            ContactSpec(f.name, "surface", None, f.half_length_x_m, f.half_length_y_m, f.mu)
            for f in feet
        ),
        tags=dict(tags or {}),
        source=source,
        rate_hz=float(1.0 / np.median(np.diff(t_s))) if T > 1 else None,
    )
    with LogWriter(out, meta, start_time_ns=int(times_ns[0])) as w:
        for k in range(T):
            contacts = []
            for j, f in enumerate(feet):
                wr = world_wrenches[f.name][k] if f.name in world_wrenches else None
                if wr is not None and not np.all(np.isfinite(wr)):
                    wr = None  # not measured at this tick: kinematic contact detection
                if wr is not None and len(wr) == 3:
                    wr = np.concatenate([wr, np.zeros(3)])
                if wr is not None:
                    active = float(wr[:3] @ sole_R[k, j][:, 2]) > f_thr
                else:
                    active = (
                        sole_p[k, j, 2] - ground < height_threshold_m
                        and float(np.linalg.norm(sole_v[k, j])) < speed_threshold_mps
                    )
                contacts.append(
                    {
                        "name": f.name,
                        "active": bool(active),
                        "position_m": sole_p[k, j],
                        "quat_wxyz": quat_wxyz_from_matrix(sole_R[k, j]),
                        "wrench_N_Nm": wr,
                    }
                )
            dist = None
            if push_force_N is not None and np.linalg.norm(push_force_N[k]) > 0:
                dist = {
                    "force_N": push_force_N[k],
                    "point_m": com[k] if push_point_m is None else push_point_m[k],
                }
            w.write_tick(
                int(times_ns[k]),
                state={
                    "base_position_m": p_base[k],
                    "base_quat_wxyz": q_base_wxyz[k],
                    "base_linear_velocity_mps": v_base_world[k],
                    "base_angular_velocity_radps": w_base_world[k],
                    "joint_positions": qj[k],
                    "joint_velocities": dqj[k],
                },
                centroidal={
                    "com_m": com[k],
                    "com_velocity_mps": vcom[k],
                    "dcm_m": dcm[k],
                    "tau_c_Nm": tau_c[k],
                    "angular_momentum_Nms": L[k],
                    "com_acceleration_mps2": acc[k],
                },
                contacts=contacts,
                disturbance=dist,
            )
    return Path(out)
