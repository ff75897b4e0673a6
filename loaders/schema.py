"""The ecmp_viz log schema: version, channel topics, JSON Schemas, metadata record.

A log is an MCAP file with JSON messages (message encoding ``"json"``) and one
JSON Schema per channel (schema encoding ``"jsonschema"``), so Foxglove and
other MCAP tools open it as is. See ``loaders/SCHEMA.md`` for the field list.

Versioning: ``"ecmp_viz/MAJOR.MINOR"``. A minor version only adds optional
fields; a reader reads every minor version of its major version and rejects
another major version with :class:`loaders.errors.SchemaVersionError`.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ecmp_viz.geometry.constraints import KINDS
from ecmp_viz.spatial import GRAVITY_MPS2
from loaders.errors import LogFormatError, SchemaVersionError

SCHEMA_MAJOR = 1
SCHEMA_MINOR = 2
SCHEMA_VERSION = f"ecmp_viz/{SCHEMA_MAJOR}.{SCHEMA_MINOR}"
#: Key of the channel metadata entry that carries the schema version.
CHANNEL_VERSION_KEY = "ecmp_viz_schema"

TOPIC_META = "/ecmp/meta"
TOPIC_STATE = "/ecmp/state"
TOPIC_CENTROIDAL = "/ecmp/centroidal"
TOPIC_CONTACTS = "/ecmp/contacts"
TOPIC_CONTROLLER = "/ecmp/controller"
TOPIC_DISTURBANCE = "/ecmp/disturbance"
#: The per-frame results of ``ecmp-viz analyze`` (``DIR/analysis.mcap``, not a log channel).
ANALYSIS_TOPIC = "/ecmp/analysis"

#: Topics every log must have.
REQUIRED_TOPICS = (TOPIC_META, TOPIC_STATE, TOPIC_CENTROIDAL, TOPIC_CONTACTS)
#: Topics that may be written once per tick.
TICK_TOPICS = (TOPIC_STATE, TOPIC_CENTROIDAL, TOPIC_CONTACTS, TOPIC_CONTROLLER)
ALL_TOPICS = (*TICK_TOPICS, TOPIC_DISTURBANCE, TOPIC_META)

_VERSION_RE = re.compile(r"^ecmp_viz/(\d+)\.(\d+)$")

CONTACT_TYPES = ("surface", "point")


def check_version(version: object, path: str | Path) -> tuple[int, int]:
    """Parse a schema version string and reject another major version.

    Args:
        version: the string found in the file, e.g. ``"ecmp_viz/1.0"``.
        path: file name, for the error message.

    Returns:
        (major, minor).

    Raises:
        LogFormatError: the string is not of the form ``ecmp_viz/MAJOR.MINOR``.
        SchemaVersionError: MAJOR differs from :data:`SCHEMA_MAJOR`.
    """
    m = _VERSION_RE.match(version) if isinstance(version, str) else None
    if m is None:
        raise LogFormatError(path, f"bad schema version {version!r} (expected 'ecmp_viz/M.m')")
    major, minor = int(m.group(1)), int(m.group(2))
    if major != SCHEMA_MAJOR:
        raise SchemaVersionError(path, str(version), SCHEMA_VERSION)
    return major, minor


# --------------------------------------------------------------------------- JSON Schemas


# The stored schemas are written in the dialect Foxglove's JSON Schema parser reads
# (one "type" string per field; objects with "properties"; arrays of numbers,
# strings, booleans or objects; "oneOf" only for numeric enums), so its Plot and
# message-path panels get typed fields. Nullability is OpenAPI's "nullable": true
# (honoured by ajv; :func:`validation_schema` turns it into standard JSON Schema),
# and what that dialect cannot say (vertex lists [[x, y], ...]) lives in an "allOf"
# sibling that validators apply and Foxglove ignores.


def _vec(n: int | None, description: str, nullable: bool = False) -> dict[str, Any]:
    s: dict[str, Any] = {
        "type": "array",
        "items": {"type": "number", "nullable": True},
        "description": description + " (null = NaN/inf)",
    }
    if n is not None:
        s["minItems"] = n
        s["maxItems"] = n
    if nullable:
        s["nullable"] = True
    return s


def _num(description: str, nullable: bool = True) -> dict[str, Any]:
    s: dict[str, Any] = {"type": "number", "description": description}
    if nullable:
        s["nullable"] = True
    return s


def _str(description: str = "", nullable: bool = False, enum: Any = None) -> dict[str, Any]:
    s: dict[str, Any] = {"type": "string"}
    if description:
        s["description"] = description
    if enum is not None:
        s["enum"] = [*enum, None] if nullable else list(enum)
    if nullable:
        s["nullable"] = True
    return s


def validation_schema(schema: Any) -> Any:
    """Standard JSON Schema (2020-12) of a stored schema: ``nullable`` becomes a type list.

    For validators without OpenAPI's ``nullable`` (Python's ``jsonschema``).
    """
    if isinstance(schema, list):
        return [validation_schema(x) for x in schema]
    if not isinstance(schema, dict):
        return schema
    out = {k: validation_schema(v) for k, v in schema.items() if k != "nullable"}
    if schema.get("nullable") is True and isinstance(out.get("type"), str):
        out["type"] = [out["type"], "null"]
    return out


def _obj(title: str, props: dict[str, Any], required: list[str]) -> dict[str, Any]:
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "properties": props,
        "required": required,
    }


_CONTACT_ITEM = {
    "type": "object",
    "properties": {
        "name": {"type": "string"},
        "type": _str(enum=CONTACT_TYPES),
        "active": {"type": "boolean", "description": "in contact at this tick"},
        "position_m": _vec(3, "contact frame origin, world [m]"),
        "quat_wxyz": _vec(4, "R_world_contact as a unit quaternion, w first"),
        "normal": _vec(3, "contact normal n (third column of R_world_contact), world"),
        "mu": _num("friction coefficient; null = force-closure grasp (point contacts)"),
        "half_length_x_m": _num("surface: half length along t_x [m]"),
        "half_length_y_m": _num("surface: half length along t_y [m]"),
        "f_min_N": _num("surface: minimum normal force [N]"),
        "f_n_min_N": _num("point: minimum normal force [N]"),
        "f_n_max_N": _num("point: maximum normal force [N]"),
        "f_t_max_N": _num("point: maximum tangential force per axis [N]"),
        "wrench_N_Nm": _vec(
            6,
            "measured (fx, fy, fz, tx, ty, tz), world, about position_m; null: not measured",
            True,
        ),
    },
    "required": [
        "name",
        "type",
        "active",
        "position_m",
        "quat_wxyz",
        "normal",
        "mu",
        "wrench_N_Nm",
    ],
}

_CONTACT_SPEC = {
    "type": "object",
    "description": "static contact geometry and limits (defaults of the per-tick records)",
    "properties": {
        "name": {"type": "string"},
        "type": _str(enum=CONTACT_TYPES),
        "frame": _str("robot link of the contact", nullable=True),
        "half_length_x_m": _num("surface: half length along t_x [m]"),
        "half_length_y_m": _num("surface: half length along t_y [m]"),
        "mu": _num("friction coefficient; null = force-closure grasp"),
        "f_min_N": _num("surface: minimum normal force [N]"),
        "f_n_min_N": _num("point: minimum normal force [N]"),
        "f_n_max_N": _num("point: maximum normal force [N]"),
        "f_t_max_N": _num("point: maximum tangential force per axis [N]"),
        "cop_bounds_m": _vec(
            4, "reduced CoP area x_min, x_max, y_min, y_max in the contact frame [m]", True
        ),
    },
    "required": ["name", "type"],
}

JSON_SCHEMAS: dict[str, dict[str, Any]] = {
    TOPIC_META: _obj(
        "ecmp_viz.Meta",
        {
            "schema_version": {"type": "string", "pattern": r"^ecmp_viz/\d+\.\d+$"},
            "robot_name": {"type": "string"},
            "joint_names": {"type": "array", "items": {"type": "string"}},
            "mass_kg": _num("total mass [kg]", nullable=False),
            "delta_z_m": _num("DCM parameter Δz [m]", nullable=False),
            "gravity_mps2": _num("gravity [m/s²]", nullable=False),
            "model_format": _str(enum=("urdf", "mjcf", "none")),
            "model_path": _str("robot model file, relative to assets/ or absolute", True),
            "model_xml": _str("embedded robot model", nullable=True),
            "gains": {
                "type": "object",
                "properties": {"k_nom": _num("[1/s]", False), "k_hhv": _num("[1/s]", False)},
                "additionalProperties": {"type": "number"},
            },
            "contacts": {"type": "array", "items": _CONTACT_SPEC},
            "tags": {
                "type": "object",
                "properties": {},
                "additionalProperties": {"type": ["string", "number", "boolean", "null"]},
            },
            "tick_topics": {"type": "array", "items": _str(enum=TICK_TOPICS)},
            "rate_hz": _num("nominal tick rate [Hz]"),
            "source": {"type": "string"},
        },
        ["schema_version", "robot_name", "joint_names", "mass_kg", "delta_z_m", "tick_topics"],
    ),
    TOPIC_STATE: _obj(
        "ecmp_viz.State",
        {
            "base_position_m": _vec(3, "floating base position, world [m]"),
            "base_quat_wxyz": _vec(4, "floating base orientation, w first"),
            "base_linear_velocity_mps": _vec(3, "base linear velocity, world [m/s]"),
            "base_angular_velocity_radps": _vec(3, "base angular velocity, world [rad/s]"),
            "joint_positions": _vec(None, "joint positions in meta.joint_names order [rad|m]"),
            "joint_velocities": _vec(None, "joint velocities [rad/s|m/s]"),
        },
        [
            "base_position_m",
            "base_quat_wxyz",
            "base_linear_velocity_mps",
            "base_angular_velocity_radps",
            "joint_positions",
            "joint_velocities",
        ],
    ),
    TOPIC_CENTROIDAL: _obj(
        "ecmp_viz.Centroidal",
        {
            "com_m": _vec(3, "centre of mass, world [m]"),
            "com_velocity_mps": _vec(3, "CoM velocity, world [m/s]"),
            "dcm_m": _vec(3, "3D DCM ξ = x + b ẋ, world [m]"),
            "tau_c_Nm": _vec(3, "torque about the CoM τ_c = dL/dt [N·m]"),
            "angular_momentum_Nms": _vec(3, "angular momentum about the CoM L, world [N·m·s]"),
            "com_acceleration_mps2": _vec(3, "CoM acceleration [m/s²]; null: not logged", True),
        },
        ["com_m", "com_velocity_mps", "dcm_m", "tau_c_Nm", "angular_momentum_Nms"],
    ),
    TOPIC_CONTACTS: _obj(
        "ecmp_viz.Contacts",
        {"contacts": {"type": "array", "items": _CONTACT_ITEM}},
        ["contacts"],
    ),
    TOPIC_CONTROLLER: _obj(
        "ecmp_viz.Controller",
        {
            "dcm_desired_m": _vec(3, "desired DCM ξ^d [m]"),
            "ecmp_desired_m": _vec(3, "desired eCMP e^d [m]"),
            "ecmp_nominal_xy_m": _vec(2, "nominal eCMP e^nom_xy (eq. 63) [m]"),
            "ecmp_ankle_xy_m": _vec(2, "ankle eCMP e^ankle (eq. 64) [m]"),
            "ecmp_cmd_xy_m": _vec(2, "commanded eCMP e^cmd_xy [m]"),
            "e_z_cmd_m": _num("commanded vertical eCMP e_z^cmd [m]"),
            "tau_c_cmd_Nm": _vec(3, "commanded torque about the CoM τ_c^cmd [N·m]"),
            "vdot": {
                "type": "object",
                "properties": {k: _num(f"V̇_{k}") for k in ("nom", "ankle", "hhv", "cmd")},
                "required": ["nom", "ankle", "hhv", "cmd"],
            },
            "phase": {
                "type": "string",
                "description": "nominal | ankle_saturated | hip_height | step | ...",
            },
            "law": {
                "type": "object",
                "nullable": True,
                "description": "what the ankle QP (eq. 64) and the law saw, before the "
                "realisation QP (schema 1.2; absent/null: not reported)",
                "properties": {
                    "tau_c_Nm": _vec(3, "τ_c the ankle QP saw [N·m]"),
                    "e_z_m": _num("e_z of the law (eq. 22's z row) [m]"),
                },
                "required": ["tau_c_Nm", "e_z_m"],
            },
            "step": {
                "type": "object",
                "nullable": True,
                "description": "step quantities while a foot swings (null: no step)",
                "properties": {
                    "active": {"type": "boolean", "description": "the step strategy adjusts"},
                    "foot": {"type": "string", "description": "the swing foot's contact name"},
                    "target_m": _vec(3, "touchdown target (adjusted) [m]"),
                    "planned_m": _vec(3, "the plan's touchdown before the adjustment [m]"),
                    "t_remaining_s": _num("time to touchdown [s]"),
                    "delta_e1_required_xy_m": _vec(2, "Δe_1 = Δξ / C_ξ,1 (eq. 76) [m]"),
                    "delta_e1_xy_m": _vec(2, "the e_1 shift eq. 75 uses (Δe_1 or Δe_ankle) [m]"),
                    "delta_e_ankle_xy_m": _vec(2, "Δe_ankle of the step strategy (eq. 77) [m]"),
                },
            },
        },
        [
            "dcm_desired_m",
            "ecmp_desired_m",
            "ecmp_nominal_xy_m",
            "ecmp_ankle_xy_m",
            "ecmp_cmd_xy_m",
            "e_z_cmd_m",
            "tau_c_cmd_Nm",
            "vdot",
            "phase",
        ],
    ),
    TOPIC_DISTURBANCE: _obj(
        "ecmp_viz.Disturbance",
        {
            "force_N": _vec(3, "external push force, world [N]"),
            "point_m": _vec(3, "point of application, world [m]"),
            "body": _str("pushed body", nullable=True),
        },
        ["force_N", "point_m"],
    ),
}

SCHEMA_NAMES = {topic: s["title"] for topic, s in JSON_SCHEMAS.items()}


def _polygon(description: str) -> dict[str, Any]:
    """A CCW vertex list [[x, y], ...] [m] or null (standard JSON Schema: in "allOf")."""
    return {
        "type": ["array", "null"],
        "items": {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2},
        "description": description,
    }


_POLYGONS = {
    "feasible": "modulated feasible set (realised e_z, τ_c)",
    "ankle": "ankle set (the law's e_z, τ_c, else the commanded ones), null without a controller",
    "recovering": "feasible ∩ DCM half-plane (eq. 57), null without a DCM state",
}

#: ``/ecmp/analysis`` (analysis.mcap): one message per analysed frame. Polygons are CCW
#: vertex lists [[x, y], ...] [m], world, horizontal sections; ``[]`` is an empty set.
CONTACT_FAMILIES = ("tilting", "sliding", "twisting_upper", "twisting_lower", "lifting")
CONTACT_STATE_SOURCES = ("wrench", "kinematics", "unknown")

ANALYSIS_JSON_SCHEMA = _obj(
    "ecmp_viz.Analysis",
    {
        "t_ns": {"type": "integer", "minimum": 0, "description": "log time of the frame [ns]"},
        "per_kind": {
            "type": "object",
            "nullable": True,
            "description": "per-constraint sets (the ankle set's when commands are logged); "
            "null: not computed at this frame (above 100 Hz, see per_kind_section)",
            "properties": {},
            "allOf": [{"properties": {k: _polygon(f"{k} set") for k in KINDS}}],
        },
        "per_kind_section": {
            "type": "object",
            "nullable": True,
            "description": "section (e_z [m], tau_c [N·m]) of the per-constraint sets",
            "properties": {
                "e_z": _num("section height of the per-constraint sets [m]"),
                "tau_c": _vec(3, "torque about the CoM of the per-constraint sets [N·m]"),
            },
        },
        "e_real": _vec(3, "realised eCMP (eqs. 58, 17) [m]", True),
        "tau_real": _vec(3, "realised τ_c (eq. 59) [N·m]", True),
        "probe": _vec(2, "eCMP tested for the limiting constraint [m]", True),
        "in_feasible": {"type": "boolean", "nullable": True, "description": "e_real in feasible"},
        "feasible_distance": _num("signed distance of e_real to feasible, + outside [m]"),
        "limiting_distance": _num("signed distance of the probe to its set, + outside [m]"),
        "phase": _str("strategy phase"),
        "dcm_error": _num("|ξ_xy − ξ^d_xy| [m]"),
        "ankle_section_source": _str(
            "section of the ankle set: the law's e_z, τ_c (controller.law) or the logged "
            "command's; null without an ankle set",
            nullable=True,
            enum=("law", "commanded"),
        ),
        "limiting": {
            "type": "object",
            "nullable": True,
            "description": "the limiting constraint (ecmp_viz/analysis/limiting.py)",
            "properties": {
                "constraint": _str("family active nearest the probe", nullable=True, enum=KINDS),
                "contact": _str("contact whose rows are active", nullable=True),
                "margin_m": _num("signed distance of the probe to the feasible set, + inside [m]"),
            },
        },
        "limiting_constraint": _str(
            "the limiting family (older readers' 'limiting')", nullable=True, enum=KINDS
        ),
        "dcm": _vec(3, "the DCM ξ [m]", True),
        "capture_margin_ankle_m": _num("ξ_xy to the ankle feasible set, + inside [m]"),
        "capture_margin_modulated_m": _num("ξ_xy to the set at the realised e_z, τ_c [m]"),
        "contact_states": {
            "type": "array",
            "description": "per contact of the log: the constraint families at their limit",
            "items": {
                "type": "object",
                "properties": {
                    "contact": _str("contact name"),
                    **{
                        f: {"type": "boolean", "description": f"{f} (at the limit)"}
                        for f in ("tilting", "sliding", "twisting_upper", "twisting_lower")
                    },
                    "lifting": {"type": "boolean", "description": "normal force ~ 0"},
                    "source": _str("what the state is read from", enum=CONTACT_STATE_SOURCES),
                    "margins": {
                        "type": "object",
                        "description": "relative margin per family, >= 0 inside",
                        "properties": {f: _num(f"{f} margin (relative)") for f in CONTACT_FAMILIES},
                    },
                },
            },
        },
    },
    ["t_ns", "per_kind", "feasible", "phase"],
)
ANALYSIS_JSON_SCHEMA["allOf"] = [{"properties": {k: _polygon(d) for k, d in _POLYGONS.items()}}]

_ALL_SCHEMAS = {**JSON_SCHEMAS, ANALYSIS_TOPIC: ANALYSIS_JSON_SCHEMA}


def schema_bytes(topic: str) -> bytes:
    """The JSON Schema of a channel, UTF-8 encoded, as stored in the MCAP Schema record."""
    return json.dumps(_ALL_SCHEMAS[topic], ensure_ascii=False).encode()


# --------------------------------------------------------------------------- metadata


@dataclass(frozen=True)
class ContactSpec:
    """Static description of one possible contact (a foot sole, a hand point).

    Attributes:
        name: contact name, as in the contacts channel.
        type: ``"surface"`` or ``"point"``.
        frame: robot frame (link) the contact is attached to, if any.
        half_length_x_m: surface: half length of the rectangle along t_x [m].
        half_length_y_m: surface: half length along t_y [m].
        mu: friction coefficient (None: force-closure grasp).
        f_min_N: surface: minimum normal force [N].
        f_n_min_N: point: minimum normal force [N].
        f_n_max_N: point: maximum normal force [N].
        f_t_max_N: point: maximum tangential force per axis [N].
        cop_bounds_m: surface: reduced CoP area (x_min, x_max, y_min, y_max) [m] in the
            contact frame, or None for the whole rectangle (schema 1.1).
    """

    name: str
    type: str
    frame: str | None = None
    half_length_x_m: float | None = None
    half_length_y_m: float | None = None
    mu: float | None = 0.5
    f_min_N: float = 0.0
    f_n_min_N: float | None = None
    f_n_max_N: float | None = None
    f_t_max_N: float | None = 35.0
    cop_bounds_m: tuple[float, float, float, float] | None = None

    def __post_init__(self) -> None:
        where = f"contact spec {self.name!r}"
        if self.cop_bounds_m is not None:
            cb = tuple(float(v) for v in self.cop_bounds_m)
            if len(cb) != 4 or not all(math.isfinite(v) for v in cb):
                raise ValueError(f"{where}: cop_bounds_m must be 4 finite numbers")
            object.__setattr__(self, "cop_bounds_m", cb)
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"{where}: name must be a non-empty string")
        if self.type not in CONTACT_TYPES:
            raise ValueError(f"{where}: type must be one of {CONTACT_TYPES}, got {self.type!r}")
        if self.type == "surface":
            for f in ("half_length_x_m", "half_length_y_m"):
                v = getattr(self, f)
                if v is None or not math.isfinite(v) or v <= 0:
                    raise ValueError(f"{where}: {f} must be a positive number, got {v!r}")
        if self.mu is not None and (not math.isfinite(self.mu) or self.mu < 0):
            raise ValueError(f"{where}: mu must be >= 0 or None, got {self.mu!r}")

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict (keys as the attributes)."""
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        if d["cop_bounds_m"] is not None:
            d["cop_bounds_m"] = list(d["cop_bounds_m"])
        return d

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> ContactSpec:
        """Inverse of :meth:`to_json`; unknown keys are ignored (forward compatible)."""
        return cls(**{k: d[k] for k in cls.__dataclass_fields__ if k in d})


@dataclass(frozen=True)
class LogMeta:
    """The one metadata record of a log (channel ``/ecmp/meta``).

    Attributes:
        robot_name: robot name, e.g. ``"toro"``.
        joint_names: actuated joint names, the order of the state arrays.
        mass_kg: total mass [kg].
        delta_z_m: DCM parameter Δz [m] (b = sqrt(Δz / g)).
        gravity_mps2: gravity magnitude [m/s²].
        model_format: ``"urdf"``, ``"mjcf"`` or ``"none"``.
        model_path: model file, relative to ``assets/`` or absolute, or None.
        model_xml: the model embedded as text, or None.
        gains: controller gains, e.g. ``{"k_nom": 3.0, "k_hhv": 5.0}`` [1/s].
        contacts: static contact geometry.
        tags: free-form tags (policy, seed, scenario, ...): str/number/bool values.
        tick_topics: topics written at every tick (state, centroidal, contacts always).
        rate_hz: nominal tick rate [Hz], or None.
        source: what wrote the log (``"ecmp_viz.sim"``, ``"ros2bag"``, ``"rollout"``).
        schema_version: version string of the schema the log follows.
    """

    robot_name: str
    joint_names: tuple[str, ...]
    mass_kg: float
    delta_z_m: float
    gravity_mps2: float = GRAVITY_MPS2
    model_format: str = "none"
    model_path: str | None = None
    model_xml: str | None = None
    gains: Mapping[str, float] = field(default_factory=dict)
    contacts: tuple[ContactSpec, ...] = ()
    tags: Mapping[str, Any] = field(default_factory=dict)
    tick_topics: tuple[str, ...] = (TOPIC_STATE, TOPIC_CENTROIDAL, TOPIC_CONTACTS)
    rate_hz: float | None = None
    source: str = "unknown"
    schema_version: str = SCHEMA_VERSION

    def __post_init__(self) -> None:
        object.__setattr__(self, "joint_names", tuple(self.joint_names))
        object.__setattr__(self, "contacts", tuple(self.contacts))
        object.__setattr__(self, "tick_topics", tuple(self.tick_topics))
        object.__setattr__(self, "gains", dict(self.gains))
        object.__setattr__(self, "tags", dict(self.tags))
        if not isinstance(self.robot_name, str):
            raise ValueError("meta: robot_name must be a string")
        if not all(isinstance(n, str) for n in self.joint_names):
            raise ValueError("meta: joint_names must be strings")
        if len(set(self.joint_names)) != len(self.joint_names):
            raise ValueError("meta: joint_names has duplicates")
        for f in ("mass_kg", "delta_z_m", "gravity_mps2"):
            v = getattr(self, f)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"meta: {f} must be a positive number, got {v!r}")
        if self.model_format not in ("urdf", "mjcf", "none"):
            raise ValueError(
                f"meta: model_format must be urdf|mjcf|none, got {self.model_format!r}"
            )
        for t in (TOPIC_STATE, TOPIC_CENTROIDAL, TOPIC_CONTACTS):
            if t not in self.tick_topics:
                raise ValueError(f"meta: tick_topics must contain {t}")
        for t in self.tick_topics:
            if t not in TICK_TOPICS:
                raise ValueError(f"meta: tick_topics: unknown topic {t!r}")
        for k, v in self.gains.items():
            if not isinstance(v, (int, float)):
                raise ValueError(f"meta: gains[{k!r}] must be a number, got {v!r}")
        for k, v in self.tags.items():
            if not isinstance(v, (str, int, float, bool)) and v is not None:
                raise ValueError(f"meta: tags[{k!r}] must be str, number or bool, got {v!r}")
        names = [c.name for c in self.contacts]
        if len(set(names)) != len(names):
            raise ValueError("meta: contact names must be unique")

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict, the payload of the ``/ecmp/meta`` message."""
        return {
            "schema_version": self.schema_version,
            "robot_name": self.robot_name,
            "joint_names": list(self.joint_names),
            "mass_kg": float(self.mass_kg),
            "delta_z_m": float(self.delta_z_m),
            "gravity_mps2": float(self.gravity_mps2),
            "model_format": self.model_format,
            "model_path": self.model_path,
            "model_xml": self.model_xml,
            "gains": dict(self.gains),
            "contacts": [c.to_json() for c in self.contacts],
            "tags": dict(self.tags),
            "tick_topics": list(self.tick_topics),
            "rate_hz": self.rate_hz,
            "source": self.source,
        }

    @classmethod
    def from_json(cls, d: Any, path: str | Path) -> LogMeta:
        """Validate and build the metadata from a decoded ``/ecmp/meta`` message.

        Raises:
            SchemaVersionError: another major schema version.
            LogFormatError: a field is missing or malformed.
        """
        if not isinstance(d, dict):
            raise LogFormatError(path, f"{TOPIC_META}: message is not a JSON object")
        check_version(d.get("schema_version"), path)
        try:
            return cls(
                robot_name=d["robot_name"],
                joint_names=tuple(d["joint_names"]),
                mass_kg=d["mass_kg"],
                delta_z_m=d["delta_z_m"],
                gravity_mps2=d.get("gravity_mps2", GRAVITY_MPS2),
                model_format=d.get("model_format", "none"),
                model_path=d.get("model_path"),
                model_xml=d.get("model_xml"),
                gains=d.get("gains") or {},
                contacts=tuple(ContactSpec.from_json(c) for c in d.get("contacts") or ()),
                tags=d.get("tags") or {},
                tick_topics=tuple(d["tick_topics"]),
                rate_hz=d.get("rate_hz"),
                source=d.get("source", "unknown"),
                schema_version=d["schema_version"],
            )
        except KeyError as e:
            raise LogFormatError(path, f"{TOPIC_META}: missing field {e.args[0]!r}") from None
        except (TypeError, ValueError) as e:
            raise LogFormatError(path, f"{TOPIC_META}: {e}") from None
