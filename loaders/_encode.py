"""Fast JSON encoding of per-tick records (the writer's hot path).

``json.dumps`` walks dicts and formats each float through ``repr`` (~0.3–0.5 µs
per float on this machine); at 1 kHz with ~180 floats per tick that is the
writer's whole budget. A tick here is split in two steps:

* :meth:`TickPacker.pack` validates the records and gathers every number of
  the tick into one float64 vector plus a small hashable *layout key* (contact
  names, active flags, phase string, ...). This is cheap and runs in the
  simulation's process.
* :meth:`TickRenderer.render` turns (key, vector) into the JSON messages with a
  ``%``-format template compiled once per key. This is the expensive part; the
  writer may run it in a background process.

Floats are written with ``%.17g`` (exact float64 round trip). Non-finite
values are not valid JSON: a slow path writes them as ``null``; the reader
turns ``null`` back into NaN.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NoReturn

import numpy as np

from ecmp_viz.geometry.contacts import tangent_frame
from ecmp_viz.spatial import matrix_from_quat_wxyz, quat_wxyz_from_matrix
from loaders.schema import (
    TOPIC_CENTROIDAL,
    TOPIC_CONTACTS,
    TOPIC_CONTROLLER,
    TOPIC_DISTURBANCE,
    TOPIC_STATE,
    ContactSpec,
)

F = "%.17g"

STATE_VECTORS = (
    ("base_position_m", 3),
    ("base_quat_wxyz", 4),
    ("base_linear_velocity_mps", 3),
    ("base_angular_velocity_radps", 3),
)
CENTROIDAL_VECTORS = (
    ("com_m", 3),
    ("com_velocity_mps", 3),
    ("dcm_m", 3),
    ("tau_c_Nm", 3),
    ("angular_momentum_Nms", 3),
)
CONTROLLER_VECTORS = (
    ("dcm_desired_m", 3),
    ("ecmp_desired_m", 3),
    ("ecmp_nominal_xy_m", 2),
    ("ecmp_ankle_xy_m", 2),
    ("ecmp_cmd_xy_m", 2),
    ("tau_c_cmd_Nm", 3),
)
VDOT_KEYS = ("nom", "ankle", "hhv", "cmd")
#: The optional ``controller.law`` object (schema 1.2): what the ankle QP (64) saw.
LAW_VECTORS = (("tau_c_Nm", 3),)
LAW_SCALARS = ("e_z_m",)
LAW_SIZE = sum(n for _, n in LAW_VECTORS) + len(LAW_SCALARS)
SURFACE_SCALARS = ("half_length_x_m", "half_length_y_m", "f_min_N")
POINT_SCALARS = ("f_n_min_N", "f_n_max_N", "f_t_max_N")

#: Raised by the packer as ``on_error(topic, field, message)``; must raise.
OnError = Callable[[str, str, str], None]


def fmt_value(v: float) -> str:
    """One float as JSON (``null`` when not finite)."""
    return F % v if math.isfinite(v) else "null"


def jsonable(x: Any) -> Any:
    """Numpy values and nested containers to JSON-ready Python (non-finite -> None)."""
    if isinstance(x, Mapping):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        return v if math.isfinite(v) else None
    if x is None or isinstance(x, str):
        return x
    raise TypeError(f"cannot encode {type(x).__name__} as JSON")


def dumps_small(x: Any) -> str:
    """Compact, strict JSON of a small free-form value (not on the hot path)."""
    return json.dumps(jsonable(x), separators=(",", ":"), allow_nan=False, ensure_ascii=False)


def _lit(s: str | None) -> str:
    """A JSON string literal, escaped for use inside a %-template."""
    return ("null" if s is None else json.dumps(s, ensure_ascii=False)).replace("%", "%%")


class TickPacker:
    """Validates one tick's records and packs their numbers into one vector.

    Args:
        n_joints: number of joints (length of the joint arrays).
        specs: static contact geometry from the metadata, by name (defaults).
        with_controller: whether the controller record is required.
        on_error: raises the caller's error type, given (topic, field, message).
    """

    def __init__(
        self,
        n_joints: int,
        specs: Mapping[str, ContactSpec],
        with_controller: bool,
        on_error: OnError,
    ) -> None:
        self.n_joints = n_joints
        self.specs = dict(specs)
        self.with_controller = with_controller
        self.on_error = on_error

    def pack(
        self, state: Any, centroidal: Any, contacts: Any, controller: Any, disturbance: Any
    ) -> tuple[tuple[Any, ...], np.ndarray, str]:
        """Return ``(key, values, step_json)`` for one tick.

        Raises:
            whatever ``on_error`` raises, naming the topic and field.
        """
        err = self.on_error
        parts: list[Any] = []
        st = self._mapping(TOPIC_STATE, state)
        cen = self._mapping(TOPIC_CENTROIDAL, centroidal)
        try:
            parts += [st[k] for k, _ in STATE_VECTORS]
            parts += [st["joint_positions"], st["joint_velocities"]]
            parts += [cen[k] for k, _ in CENTROIDAL_VECTORS]
        except KeyError as e:
            topic = TOPIC_STATE if e.args[0] not in dict(CENTROIDAL_VECTORS) else TOPIC_CENTROIDAL
            err(topic, str(e.args[0]), "missing")
        acc = cen.get("com_acceleration_mps2")
        if acc is not None:
            parts.append(acc)
        if isinstance(contacts, Mapping) or not isinstance(contacts, Sequence):
            err(TOPIC_CONTACTS, "contacts", "expected a sequence of mappings")
        ckeys = tuple(self._contact(i, c, parts) for i, c in enumerate(contacts))
        ctl_key = None
        step = "null"
        if (controller is None) == self.with_controller:
            err(
                TOPIC_CONTROLLER,
                "controller",
                "required (meta.tick_topics has it)"
                if self.with_controller
                else "given, but meta.tick_topics lacks /ecmp/controller",
            )
        if controller is not None:
            ctl_key, step = self._controller(controller, parts)
        dist_key: tuple[Any, ...] = ()
        if disturbance is not None:
            d = self._mapping(TOPIC_DISTURBANCE, disturbance)
            body = d.get("body")
            if body is not None and not isinstance(body, str):
                err(TOPIC_DISTURBANCE, "body", "expected a string or None")
            try:
                parts += [d["force_N"], d["point_m"]]
            except KeyError as e:
                err(TOPIC_DISTURBANCE, str(e.args[0]), "missing")
            dist_key = (body,)
        key = (acc is not None, ckeys, ctl_key, dist_key)
        try:
            vals = np.concatenate(parts, dtype=np.float64)
        except (ValueError, TypeError):
            vals = None
        if vals is None or vals.size != layout_size(key, self.n_joints):
            self._diagnose(state, centroidal, contacts, controller, disturbance, key)
        return key, vals, step

    # -- helpers ------------------------------------------------------------

    def _mapping(self, topic: str, rec: Any) -> Mapping[str, Any]:
        if not isinstance(rec, Mapping):
            self.on_error(topic, "*", f"expected a mapping, got {type(rec).__name__}")
        return rec

    def _contact(self, i: int, c: Any, parts: list[Any]) -> tuple[Any, ...]:
        err = self.on_error
        c = self._mapping(TOPIC_CONTACTS, c)
        name = c.get("name")
        where = f"contacts[{i}]"
        if not isinstance(name, str) or not name:
            err(TOPIC_CONTACTS, f"{where}.name", "expected a non-empty string")
        spec = self.specs.get(name)
        ctype = c.get("type", spec.type if spec else None)
        if ctype not in ("surface", "point"):
            err(
                TOPIC_CONTACTS,
                f"{where}.type",
                f"{name!r}: expected 'surface' or 'point' (contact not in meta.contacts)",
            )
        q = c.get("quat_wxyz")
        if q is None:
            if c.get("rotation") is not None:
                q = quat_wxyz_from_matrix(c["rotation"])
            elif ctype == "point" and c.get("normal") is not None:
                q = quat_wxyz_from_matrix(tangent_frame(np.asarray(c["normal"], dtype=np.float64)))
            else:
                err(TOPIC_CONTACTS, f"{where}.quat_wxyz", f"{name!r}: give quat_wxyz or rotation")
        normal = c.get("normal")
        if normal is None:
            normal = matrix_from_quat_wxyz(q)[:, 2]  # the surface normal
        if "position_m" not in c:
            err(TOPIC_CONTACTS, f"{where}.position_m", f"{name!r}: missing")
        wrench = c.get("wrench_N_Nm")
        parts += [c["position_m"], q, normal]
        if wrench is not None:
            parts.append(wrench)
        mu = c["mu"] if "mu" in c else (spec.mu if spec else None)
        if mu is not None and not (
            isinstance(mu, (int, float, np.floating)) and mu >= 0 and math.isfinite(mu)
        ):
            err(TOPIC_CONTACTS, f"{where}.mu", f"{name!r}: must be a number >= 0 or None")
        scalars = [] if mu is None else [mu]
        for k in SURFACE_SCALARS if ctype == "surface" else POINT_SCALARS:
            v = c[k] if k in c else (getattr(spec, k) if spec else None)
            if v is None:
                err(TOPIC_CONTACTS, f"{where}.{k}", f"{name!r}: missing (and not in meta.contacts)")
            scalars.append(v)
        parts.append(scalars)
        return (name, ctype, bool(c.get("active", True)), wrench is not None, mu is None)

    def _controller(self, controller: Any, parts: list[Any]) -> tuple[tuple[str, bool], str]:
        err = self.on_error
        ctl = self._mapping(TOPIC_CONTROLLER, controller)
        try:
            parts += [ctl[k] for k, _ in CONTROLLER_VECTORS]
            vd = ctl["vdot"]
            e_z = ctl["e_z_cmd_m"]
            phase = ctl["phase"]
        except KeyError as e:
            err(TOPIC_CONTROLLER, str(e.args[0]), "missing")
        if not isinstance(vd, Mapping) or any(k not in vd for k in VDOT_KEYS):
            err(TOPIC_CONTROLLER, "vdot", f"expected a mapping with keys {VDOT_KEYS}")
        parts.append([e_z, *(vd[k] for k in VDOT_KEYS)])
        if not isinstance(phase, str):
            err(TOPIC_CONTROLLER, "phase", "expected a string")
        law = ctl.get("law")
        if law is not None:
            if not isinstance(law, Mapping):
                err(TOPIC_CONTROLLER, "law", "expected a mapping or None")
            try:
                parts += [law[k] for k, _ in LAW_VECTORS]
                parts.append([law[k] for k in LAW_SCALARS])
            except KeyError as e:
                err(TOPIC_CONTROLLER, f"law.{e.args[0]}", "missing")
        step = ctl.get("step")
        try:
            step_s = "null" if step is None else dumps_small(step)
        except (TypeError, ValueError) as e:
            err(TOPIC_CONTROLLER, "step", str(e))
        return (phase, law is not None), step_s

    def _diagnose(
        self,
        state: Any,
        centroidal: Any,
        contacts: Any,
        controller: Any,
        disturbance: Any,
        key: tuple[Any, ...],
    ) -> NoReturn:
        checks: list[tuple[str, str, Any, int]] = []
        checks += [(TOPIC_STATE, k, state[k], n) for k, n in STATE_VECTORS]
        checks += [
            (TOPIC_STATE, k, state[k], self.n_joints)
            for k in ("joint_positions", "joint_velocities")
        ]
        checks += [(TOPIC_CENTROIDAL, k, centroidal[k], n) for k, n in CENTROIDAL_VECTORS]
        if key[0]:
            checks.append(
                (TOPIC_CENTROIDAL, "com_acceleration_mps2", centroidal["com_acceleration_mps2"], 3)
            )
        for i, c in enumerate(contacts):
            checks.append((TOPIC_CONTACTS, f"contacts[{i}].position_m", c["position_m"], 3))
            for k, n in (("quat_wxyz", 4), ("normal", 3), ("wrench_N_Nm", 6)):
                if c.get(k) is not None:
                    checks.append((TOPIC_CONTACTS, f"contacts[{i}].{k}", c[k], n))
        if controller is not None:
            checks += [(TOPIC_CONTROLLER, k, controller[k], n) for k, n in CONTROLLER_VECTORS]
            checks.append((TOPIC_CONTROLLER, "e_z_cmd_m", controller["e_z_cmd_m"], 0))
            checks += [(TOPIC_CONTROLLER, f"vdot.{k}", controller["vdot"][k], 0) for k in VDOT_KEYS]
            law = controller.get("law")
            if law is not None:
                checks += [(TOPIC_CONTROLLER, f"law.{k}", law[k], n) for k, n in LAW_VECTORS]
                checks += [(TOPIC_CONTROLLER, f"law.{k}", law[k], 0) for k in LAW_SCALARS]
        if disturbance is not None:
            checks += [(TOPIC_DISTURBANCE, k, disturbance[k], 3) for k in ("force_N", "point_m")]
        for topic, field, v, n in checks:
            try:
                a = np.asarray(v, dtype=np.float64)
            except (TypeError, ValueError) as e:
                self.on_error(topic, field, f"not numeric: {e}")
            if n == 0 and a.ndim != 0:
                self.on_error(topic, field, f"expected a number, got shape {a.shape}")
            if n > 0 and a.shape != (n,):
                self.on_error(topic, field, f"expected shape ({n},), got {a.shape}")
        self.on_error(TOPIC_CONTACTS, "contacts", "a scalar field is not a number")
        raise AssertionError("on_error must raise")  # pragma: no cover


def layout_size(key: tuple[Any, ...], n_joints: int) -> int:
    """Number of floats a tick with this layout key holds."""
    acc, ckeys, ctl, dist = key
    n = 13 + 2 * n_joints + 15 + (3 if acc else 0)
    for _name, _ctype, _active, has_wrench, mu_none in ckeys:
        n += 10 + (6 if has_wrench else 0) + (0 if mu_none else 1) + 3
    if ctl is not None:
        n += 15 + 5 + (LAW_SIZE if ctl[1] else 0)
    if dist:
        n += 6
    return n


def _vec_parts(fields: Sequence[tuple[str, int]], ph: str) -> list[str]:
    return [f"{json.dumps(k)}:[{','.join([ph] * n)}]" for k, n in fields]


def _scalar_parts(keys: Sequence[str], ph: str) -> list[str]:
    return [f"{json.dumps(k)}:{ph}" for k in keys]


class TickRenderer:
    """Turns packed ticks into JSON message payloads (compiled per layout key).

    Args:
        n_joints: number of joints.
    """

    def __init__(self, n_joints: int) -> None:
        self.n_joints = n_joints
        self._cache: dict[tuple[Any, ...], tuple[list[tuple[str, int, int, str]], list[str]]] = {}

    def _compile(self, key: tuple[Any, ...], ph: str) -> list[tuple[str, int, int, str]]:
        acc, ckeys, ctl, dist = key
        nj = self.n_joints
        out: list[tuple[str, int, int, str]] = []
        pos = 0

        def add(topic: str, n: int, tmpl: str) -> None:
            nonlocal pos
            out.append((topic, pos, pos + n, tmpl))
            pos += n

        sv = [*STATE_VECTORS, ("joint_positions", nj), ("joint_velocities", nj)]
        add(TOPIC_STATE, 13 + 2 * nj, "{" + ",".join(_vec_parts(sv, ph)) + "}")
        cv = [*CENTROIDAL_VECTORS] + ([("com_acceleration_mps2", 3)] if acc else [])
        body = ",".join(_vec_parts(cv, ph)) + ("" if acc else ',"com_acceleration_mps2":null')
        add(TOPIC_CENTROIDAL, 15 + (3 if acc else 0), "{" + body + "}")
        items = []
        n_c = 0
        for name, ctype, active, has_wrench, mu_none in ckeys:
            vecs = [("position_m", 3), ("quat_wxyz", 4), ("normal", 3)]
            if has_wrench:
                vecs.append(("wrench_N_Nm", 6))
            scal = ([] if mu_none else ["mu"]) + list(
                SURFACE_SCALARS if ctype == "surface" else POINT_SCALARS
            )
            lits = [
                f'"name":{_lit(name)}',
                f'"type":"{ctype}"',
                f'"active":{"true" if active else "false"}',
            ]
            if not has_wrench:
                lits.append('"wrench_N_Nm":null')
            if mu_none:
                lits.append('"mu":null')
            items.append(
                "{" + ",".join(lits + _vec_parts(vecs, ph) + _scalar_parts(scal, ph)) + "}"
            )
            n_c += sum(n for _, n in vecs) + len(scal)
        add(TOPIC_CONTACTS, n_c, '{"contacts":[' + ",".join(items) + "]}")
        if ctl is not None:
            phase, has_law = ctl
            body = ",".join(_vec_parts(CONTROLLER_VECTORS, ph) + _scalar_parts(["e_z_cmd_m"], ph))
            vd = ",".join(f'"{k}":{ph}' for k in VDOT_KEYS)
            law = ""
            if has_law:  # after vdot in the vector, as TickPacker._controller packs it
                lp = _vec_parts(LAW_VECTORS, ph) + _scalar_parts(LAW_SCALARS, ph)
                law = ',"law":{' + ",".join(lp) + "}"
            add(
                TOPIC_CONTROLLER,
                20 + (LAW_SIZE if has_law else 0),
                "{" + body + ',"vdot":{' + vd + "}" + law + ',"phase":' + _lit(phase) + ',"step":',
            )
        if dist:
            body = ",".join(_vec_parts([("force_N", 3), ("point_m", 3)], ph))
            add(TOPIC_DISTURBANCE, 6, "{" + body + ',"body":' + _lit(dist[0]) + "}")
        return out

    def render(self, key: tuple[Any, ...], vals: np.ndarray, step: str) -> list[tuple[str, str]]:
        """Return ``[(topic, json_text), ...]`` for one packed tick."""
        entry = self._cache.get(key)
        if entry is None:
            fast = self._compile(key, F)
            slow = [t for *_, t in self._compile(key, "%s")]
            entry = self._cache[key] = (fast, slow)
        fast, slow = entry
        v = vals.tolist()
        ok = bool(np.isfinite(vals).all())
        out = []
        for i, (topic, a, b, tmpl) in enumerate(fast):
            if ok:
                s = tmpl % tuple(v[a:b])
            else:
                s = slow[i] % tuple(fmt_value(x) for x in v[a:b])
            if topic == TOPIC_CONTROLLER:
                s = s + step + "}"
            out.append((topic, s))
        return out
