"""Decoded log frames: one tick of every channel, as frozen records.

A :class:`LogFrame` converts to the scenario dict of DESIGN.md contract 2 with
:meth:`LogFrame.scenario_dict`, which is what ``ecmp_viz.scenario.frame_from_dict``
and the analysis consume.

Non-finite values are stored as JSON ``null`` and come back as NaN; the names
of the fields that hold them are in :attr:`LogFrame.nonfinite_fields`, so the
analysis can skip and count such frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, overload

import numpy as np

from ecmp_viz.analysis.ankle_section import AnkleSection, ankle_section
from ecmp_viz.control.state import CentroidalState, RobotMeasurement
from ecmp_viz.spatial import matrix_from_quat_wxyz
from loaders.errors import FrameRecordError
from loaders.schema import (
    TOPIC_CENTROIDAL,
    TOPIC_CONTACTS,
    TOPIC_CONTROLLER,
    TOPIC_DISTURBANCE,
    TOPIC_STATE,
    LogMeta,
)


class _Parser:
    """Pulls typed fields out of one decoded JSON message, with precise errors."""

    def __init__(self, path: str | Path, topic: str, t: int, d: Any, bad: list[str]) -> None:
        if not isinstance(d, dict):
            raise FrameRecordError(path, topic, "*", t, "message is not a JSON object")
        self.path, self.topic, self.t, self.d, self.bad = path, topic, t, d, bad

    def err(self, field: str, msg: str) -> FrameRecordError:
        return FrameRecordError(self.path, self.topic, field, self.t, msg)

    @overload
    def vec(
        self,
        key: str,
        n: int | None = ...,
        d: Any = ...,
        label: str | None = ...,
        optional: Literal[False] = ...,
    ) -> np.ndarray: ...
    @overload
    def vec(
        self,
        key: str,
        n: int | None = ...,
        d: Any = ...,
        label: str | None = ...,
        *,
        optional: Literal[True],
    ) -> np.ndarray | None: ...
    def vec(
        self,
        key: str,
        n: int | None = None,
        d: Any = None,
        label: str | None = None,
        optional: bool = False,
    ) -> np.ndarray | None:
        d = self.d if d is None else d
        label = label or key
        v = d.get(key)
        if v is None:
            if optional:
                return None
            raise self.err(label, "missing")
        if not isinstance(v, list) or (n is not None and len(v) != n):
            want = f"{n} numbers" if n is not None else "a list of numbers"
            raise self.err(label, f"expected {want}, got {str(v)[:40]}")
        try:
            a = np.array(v, dtype=np.float64)
        except (TypeError, ValueError):
            raise self.err(label, "not numeric") from None
        if None in v:
            self.bad.append(f"{self.topic}.{label}")
        a.flags.writeable = False
        return a

    @overload
    def num(
        self, key: str, d: Any = ..., label: str | None = ..., nullable: Literal[False] = ...
    ) -> float: ...
    @overload
    def num(
        self, key: str, d: Any = ..., label: str | None = ..., *, nullable: Literal[True]
    ) -> float | None: ...
    def num(
        self, key: str, d: Any = None, label: str | None = None, nullable: bool = False
    ) -> float | None:
        """A number; JSON null is None when ``nullable``, else NaN (the field is marked bad)."""
        d = self.d if d is None else d
        label = label or key
        if key not in d:
            raise self.err(label, "missing")
        v = d[key]
        if v is None:
            if nullable:
                return None
            self.bad.append(f"{self.topic}.{label}")
            return math.nan
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.err(label, f"expected a number, got {v!r}")
        return float(v)


@dataclass(frozen=True)
class RobotState:
    """Floating base and joints. Quaternion w first; velocities in the world frame."""

    base_position_m: np.ndarray
    base_quat_wxyz: np.ndarray
    base_linear_velocity_mps: np.ndarray
    base_angular_velocity_radps: np.ndarray
    joint_positions: np.ndarray
    joint_velocities: np.ndarray

    def measurement(self, wrenches: dict[str, np.ndarray] | None = None) -> RobotMeasurement:
        """The controller's input of this tick: (q, v) in pinocchio conventions
        (quaternion xyzw; base velocities rotated into the base frame, v = Rᵀ v_world),
        with the given measured wrenches (the last step's, for touchdown detection)."""
        w, x, y, z = self.base_quat_wxyz
        R = matrix_from_quat_wxyz(self.base_quat_wxyz)
        q = np.r_[self.base_position_m, x, y, z, w, self.joint_positions]
        v = np.r_[
            R.T @ self.base_linear_velocity_mps,
            R.T @ self.base_angular_velocity_radps,
            self.joint_velocities,
        ]
        return RobotMeasurement(q, v, wrenches=wrenches)


@dataclass(frozen=True)
class Centroidal:
    """Centroidal quantities, world frame: CoM, DCM ξ, τ_c = dL/dt, L about the CoM."""

    com_m: np.ndarray
    com_velocity_mps: np.ndarray
    dcm_m: np.ndarray
    tau_c_Nm: np.ndarray
    angular_momentum_Nms: np.ndarray
    com_acceleration_mps2: np.ndarray | None

    @property
    def state(self) -> CentroidalState:
        """CoM, CoM velocity, DCM and angular momentum as the controller's centroidal state."""
        return CentroidalState(
            self.com_m, self.com_velocity_mps, self.dcm_m, self.angular_momentum_Nms
        )


@dataclass(frozen=True)
class ContactState:
    """One contact at one tick (geometry, limits, activity, measured wrench).

    ``wrench_N_Nm`` is (fx, fy, fz, tx, ty, tz) in the world frame about
    ``position_m``, or None when not measured.
    """

    name: str
    type: str
    active: bool
    position_m: np.ndarray
    quat_wxyz: np.ndarray
    normal: np.ndarray
    mu: float | None
    wrench_N_Nm: np.ndarray | None
    half_length_x_m: float | None = None
    half_length_y_m: float | None = None
    f_min_N: float | None = None
    f_n_min_N: float | None = None
    f_n_max_N: float | None = None
    f_t_max_N: float | None = None

    @property
    def R_world_contact(self) -> np.ndarray:
        """Rotation matrix, columns t_x, t_y, n."""
        return matrix_from_quat_wxyz(self.quat_wxyz)

    def scenario_dict(self) -> dict[str, Any]:
        """This contact as a DESIGN.md contract-2 contact entry."""
        if self.type == "surface":
            return {
                "type": "surface",
                "name": self.name,
                "position": self.position_m.tolist(),
                "rotation": self.R_world_contact.tolist(),
                "half_length_x": self.half_length_x_m,
                "half_length_y": self.half_length_y_m,
                "mu": self.mu,
                "f_min": self.f_min_N,
            }
        return {
            "type": "point",
            "name": self.name,
            "position": self.position_m.tolist(),
            "normal": self.normal.tolist(),
            "f_n_min": self.f_n_min_N,
            "f_n_max": self.f_n_max_N,
            "mu": self.mu,
            "f_t_max": self.f_t_max_N,
        }


@dataclass(frozen=True)
class ControllerState:
    """Controller internals of the paper's push-recovery law (eqs. 63–74).

    ``tau_c_law_Nm`` / ``e_z_law_m``: the τ_c and e_z the ankle QP (64) and the law
    saw, before the realisation QP made ``tau_c_cmd_Nm`` / ``e_z_cmd_m`` realisable
    (``controller.law``, schema 1.2); None when the log does not carry them (older
    logs, other writers).
    """

    dcm_desired_m: np.ndarray
    ecmp_desired_m: np.ndarray
    ecmp_nominal_xy_m: np.ndarray
    ecmp_ankle_xy_m: np.ndarray
    ecmp_cmd_xy_m: np.ndarray
    e_z_cmd_m: float
    tau_c_cmd_Nm: np.ndarray
    vdot: dict[str, float]
    phase: str
    step: dict[str, Any] | None
    tau_c_law_Nm: np.ndarray | None = None
    e_z_law_m: float | None = None

    def ankle_section(self) -> AnkleSection:
        """The ankle set's (e_z, τ_c) (sec. 5.1.1): the law's when logged, else the
        commanded ones (:func:`ecmp_viz.analysis.ankle_section.ankle_section`)."""
        return ankle_section(self.e_z_cmd_m, self.tau_c_cmd_Nm, self.e_z_law_m, self.tau_c_law_Nm)


@dataclass(frozen=True)
class Disturbance:
    """External push at this tick (world frame)."""

    force_N: np.ndarray
    point_m: np.ndarray
    body: str | None


@dataclass(frozen=True)
class LogFrame:
    """One tick of a log.

    Attributes:
        index: frame number in the log (0-based).
        log_time_ns: tick time [ns].
        nonfinite_fields: ``"topic.field"`` names that held NaN/inf (empty: clean).
    """

    index: int
    log_time_ns: int
    state: RobotState
    centroidal: Centroidal
    contacts: tuple[ContactState, ...]
    controller: ControllerState | None
    disturbance: Disturbance | None
    nonfinite_fields: tuple[str, ...] = ()

    @property
    def is_finite(self) -> bool:
        """True when no field of this frame held NaN or inf."""
        return not self.nonfinite_fields

    def scenario_dict(
        self, meta: LogMeta, *, e_z: float | None = None, tau_c: Any = None
    ) -> dict[str, Any]:
        """The DESIGN.md contract-2 dict of this frame (input of ``frame_from_dict``).

        Args:
            meta: the log's metadata (mass, Δz, gains).
            e_z: height of the horizontal section [m]; default the ankle set's
                (:meth:`ControllerState.ankle_section`: the law's ``e_z_law_m`` when
                logged, else the commanded ``e_z_cmd_m``) when the log has a
                controller, else 0 (ankle strategy).
            tau_c: torque about the CoM [N·m]; default the ankle set's (the law's
                ``tau_c_law_Nm``, else the commanded ``tau_c_cmd_Nm``), else (no
                controller) the logged (realised) ``tau_c_Nm``.

        Only active contacts are listed; a flight frame has ``"contacts": []``.
        """
        ctl = self.controller
        sec = None if ctl is None else ctl.ankle_section()
        if e_z is None:
            e_z = sec.e_z if sec is not None else 0.0
        if tau_c is None:
            tau_c = sec.tau_c if sec is not None else self.centroidal.tau_c_Nm
        d: dict[str, Any] = {
            "mass": meta.mass_kg,
            "com": self.centroidal.com_m.tolist(),
            "delta_z": meta.delta_z_m,
            "e_z": float(e_z),
            "tau_c": np.asarray(tau_c, dtype=float).tolist(),
            "dcm": self.centroidal.dcm_m.tolist(),
            "contacts": [c.scenario_dict() for c in self.contacts if c.active],
        }
        specs = {c.name: c for c in meta.contacts}
        for c in d["contacts"]:
            spec = specs.get(c["name"])
            if c["type"] == "surface" and spec is not None and spec.cop_bounds_m is not None:
                c["cop_bounds"] = list(spec.cop_bounds_m)
        if ctl is not None:
            d["dcm_desired"] = ctl.dcm_desired_m.tolist()
            d["ecmp_desired"] = ctl.ecmp_desired_m.tolist()
        for k in ("k_nom", "k_hhv"):
            if k in meta.gains:
                d[k] = float(meta.gains[k])
        return d


def parse_frame(
    path: str | Path, index: int, t: int, msgs: dict[str, Any], n_joints: int | None = None
) -> LogFrame:
    """Build a :class:`LogFrame` from the decoded JSON messages of one tick.

    Args:
        msgs: topic -> decoded JSON object (state, centroidal, contacts required).
        n_joints: expected length of the joint arrays (None: any).

    Raises:
        FrameRecordError: a field is missing or malformed (names topic, field, time).
    """
    bad: list[str] = []
    p = _Parser(path, TOPIC_STATE, t, msgs[TOPIC_STATE], bad)
    state = RobotState(
        p.vec("base_position_m", 3),
        p.vec("base_quat_wxyz", 4),
        p.vec("base_linear_velocity_mps", 3),
        p.vec("base_angular_velocity_radps", 3),
        p.vec("joint_positions", n_joints),
        p.vec("joint_velocities", n_joints),
    )
    p = _Parser(path, TOPIC_CENTROIDAL, t, msgs[TOPIC_CENTROIDAL], bad)
    cen = Centroidal(
        p.vec("com_m", 3),
        p.vec("com_velocity_mps", 3),
        p.vec("dcm_m", 3),
        p.vec("tau_c_Nm", 3),
        p.vec("angular_momentum_Nms", 3),
        p.vec("com_acceleration_mps2", 3, optional=True),
    )
    p = _Parser(path, TOPIC_CONTACTS, t, msgs[TOPIC_CONTACTS], bad)
    items = p.d.get("contacts")
    if not isinstance(items, list):
        raise p.err("contacts", "expected a list")
    contacts = []
    for i, c in enumerate(items):
        lab = f"contacts[{i}]"
        if not isinstance(c, dict):
            raise p.err(lab, "expected an object")
        ctype = c.get("type")
        if ctype not in ("surface", "point") or not isinstance(c.get("name"), str):
            raise p.err(lab, "needs a string 'name' and 'type' surface|point")
        kw: dict[str, Any] = {}
        keys = (
            ("half_length_x_m", "half_length_y_m", "f_min_N")
            if ctype == "surface"
            else ("f_n_min_N", "f_n_max_N", "f_t_max_N")
        )
        for k in keys:
            kw[k] = p.num(k, c, f"{lab}.{k}")
        contacts.append(
            ContactState(
                name=c["name"],
                type=ctype,
                active=bool(c.get("active", True)),
                position_m=p.vec("position_m", 3, c, f"{lab}.position_m"),
                quat_wxyz=p.vec("quat_wxyz", 4, c, f"{lab}.quat_wxyz"),
                normal=p.vec("normal", 3, c, f"{lab}.normal"),
                mu=p.num("mu", c, f"{lab}.mu", nullable=True) if "mu" in c else None,
                wrench_N_Nm=p.vec("wrench_N_Nm", 6, c, f"{lab}.wrench_N_Nm", optional=True),
                **kw,
            )
        )
    ctl = None
    if TOPIC_CONTROLLER in msgs:
        p = _Parser(path, TOPIC_CONTROLLER, t, msgs[TOPIC_CONTROLLER], bad)
        vd = p.d.get("vdot")
        if not isinstance(vd, dict):
            raise p.err("vdot", "expected an object")
        phase = p.d.get("phase")
        if not isinstance(phase, str):
            raise p.err("phase", "expected a string")
        step = p.d.get("step")
        law = p.d.get("law")
        tau_law, e_z_law = None, None
        if law is not None:
            if not isinstance(law, dict):
                raise p.err("law", "expected an object or null")
            tau_law = p.vec("tau_c_Nm", 3, law, "law.tau_c_Nm")
            e_z_law = p.num("e_z_m", law, "law.e_z_m")
        ctl = ControllerState(
            p.vec("dcm_desired_m", 3),
            p.vec("ecmp_desired_m", 3),
            p.vec("ecmp_nominal_xy_m", 2),
            p.vec("ecmp_ankle_xy_m", 2),
            p.vec("ecmp_cmd_xy_m", 2),
            p.num("e_z_cmd_m"),
            p.vec("tau_c_cmd_Nm", 3),
            {k: p.num(k, vd, f"vdot.{k}") for k in ("nom", "ankle", "hhv", "cmd")},
            phase,
            step if isinstance(step, dict) else None,
            tau_law,
            e_z_law,
        )
    dist = None
    if TOPIC_DISTURBANCE in msgs:
        p = _Parser(path, TOPIC_DISTURBANCE, t, msgs[TOPIC_DISTURBANCE], bad)
        body = p.d.get("body")
        dist = Disturbance(
            p.vec("force_N", 3), p.vec("point_m", 3), body if isinstance(body, str) else None
        )
    return LogFrame(index, t, state, cen, tuple(contacts), ctl, dist, tuple(bad))
