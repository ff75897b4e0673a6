"""Foxglove's well-known message schemas in their JSON Schema form (data, not code).

Foxglove and Lichtblick recognise a channel by its schema *name*
(``foxglove.SceneUpdate``, ``foxglove.FrameTransforms``) and decode JSON
messages against the JSON Schema stored with it. The structures below are
Foxglove's published definitions (``@foxglove/schemas`` 2.1.0,
``jsonschema`` export), rebuilt from their field lists: every
``foxglove.*`` object lists all of its fields as ``required``; ``time`` and
``duration`` are ``{sec, nsec}`` with nsec in [0, 1e9). Descriptions are
left out; ``tests/test_foxglove.py`` checks that these schemas equal
Foxglove's with the descriptions removed.

``std_msgs/String`` (``{data: string}``) is the schema Foxglove's URDF layer
reads a robot description from (the ``/robot_description`` topic).
"""

from __future__ import annotations

import json
from typing import Any

SCENE_UPDATE = "foxglove.SceneUpdate"
FRAME_TRANSFORMS = "foxglove.FrameTransforms"
STRING = "std_msgs/String"

_NUMBER = {"type": "number"}


def _msg(title: str, props: dict[str, Any]) -> dict[str, Any]:
    """A Foxglove message type: an object whose every field is required."""
    return {"title": title, "type": "object", "properties": props, "required": list(props)}


def _array(items: dict[str, Any]) -> dict[str, Any]:
    return {"type": "array", "items": items}


def _enum(title: str, names: tuple[str, ...]) -> dict[str, Any]:
    return {"title": title, "oneOf": [{"title": n, "const": i} for i, n in enumerate(names)]}


def _time(title: str, sec_min: bool) -> dict[str, Any]:
    sec: dict[str, Any] = {"type": "integer", "minimum": 0} if sec_min else {"type": "integer"}
    return {
        "type": "object",
        "title": title,
        "properties": {"sec": sec, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}},
    }


def _xyz(title: str) -> dict[str, Any]:
    return _msg(title, {"x": _NUMBER, "y": _NUMBER, "z": _NUMBER})


def _quat() -> dict[str, Any]:
    return _msg("foxglove.Quaternion", {k: _NUMBER for k in ("x", "y", "z", "w")})


def _pose() -> dict[str, Any]:
    return _msg("foxglove.Pose", {"position": _xyz("foxglove.Vector3"), "orientation": _quat()})


def _color() -> dict[str, Any]:
    return _msg("foxglove.Color", {k: _NUMBER for k in ("r", "g", "b", "a")})


def _indexed(extra: dict[str, Any]) -> dict[str, Any]:
    """Fields shared by lines and triangle lists: points, color, colors, indices."""
    return {
        **extra,
        "points": _array(_xyz("foxglove.Point3")),
        "color": _color(),
        "colors": _array(_color()),
        "indices": _array({"type": "integer", "minimum": 0}),
    }


def _sized(title: str, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    return _msg(
        title,
        {"pose": _pose(), "size": _xyz("foxglove.Vector3"), **(extra or {}), "color": _color()},
    )


def scene_update_schema() -> dict[str, Any]:
    """``foxglove.SceneUpdate``: deletions and entities of a 3D scene."""
    deletion = _msg(
        "foxglove.SceneEntityDeletion",
        {
            "timestamp": _time("time", True),
            "type": _enum("foxglove.SceneEntityDeletionType", ("MATCHING_ID", "ALL")),
            "id": {"type": "string"},
        },
    )
    arrow = _msg(
        "foxglove.ArrowPrimitive",
        {
            "pose": _pose(),
            **{k: _NUMBER for k in ("shaft_length", "shaft_diameter", "head_length")},
            "head_diameter": _NUMBER,
            "color": _color(),
        },
    )
    line = _msg(
        "foxglove.LinePrimitive",
        _indexed(
            {
                "type": _enum("foxglove.LineType", ("LINE_STRIP", "LINE_LOOP", "LINE_LIST")),
                "pose": _pose(),
                "thickness": _NUMBER,
                "scale_invariant": {"type": "boolean"},
            }
        ),
    )
    text = _msg(
        "foxglove.TextPrimitive",
        {
            "pose": _pose(),
            "billboard": {"type": "boolean"},
            "font_size": _NUMBER,
            "scale_invariant": {"type": "boolean"},
            "color": _color(),
            "text": {"type": "string"},
        },
    )
    model = _msg(
        "foxglove.ModelPrimitive",
        {
            "pose": _pose(),
            "scale": _xyz("foxglove.Vector3"),
            "color": _color(),
            "override_color": {"type": "boolean"},
            "url": {"type": "string"},
            "media_type": {"type": "string"},
            "data": {"type": "string", "contentEncoding": "base64"},
        },
    )
    entity = _msg(
        "foxglove.SceneEntity",
        {
            "timestamp": _time("time", True),
            "frame_id": {"type": "string"},
            "id": {"type": "string"},
            "lifetime": _time("duration", False),
            "frame_locked": {"type": "boolean"},
            "metadata": _array(
                _msg(
                    "foxglove.KeyValuePair",
                    {"key": {"type": "string"}, "value": {"type": "string"}},
                )
            ),
            "arrows": _array(arrow),
            "cubes": _array(_sized("foxglove.CubePrimitive")),
            "spheres": _array(_sized("foxglove.SpherePrimitive")),
            "cylinders": _array(
                _sized(
                    "foxglove.CylinderPrimitive", {"bottom_scale": _NUMBER, "top_scale": _NUMBER}
                )
            ),
            "lines": _array(line),
            "triangles": _array(
                _msg("foxglove.TriangleListPrimitive", _indexed({"pose": _pose()}))
            ),
            "texts": _array(text),
            "models": _array(model),
        },
    )
    return _msg(SCENE_UPDATE, {"deletions": _array(deletion), "entities": _array(entity)})


def frame_transforms_schema() -> dict[str, Any]:
    """``foxglove.FrameTransforms``: parent → child transforms at a time."""
    transform = _msg(
        "foxglove.FrameTransform",
        {
            "timestamp": _time("time", True),
            "parent_frame_id": {"type": "string"},
            "child_frame_id": {"type": "string"},
            "translation": _xyz("foxglove.Vector3"),
            "rotation": _quat(),
        },
    )
    return _msg(FRAME_TRANSFORMS, {"transforms": _array(transform)})


def string_schema() -> dict[str, Any]:
    """``std_msgs/String`` as JSON: ``{"data": string}`` (the URDF layer's topic source)."""
    return {
        "title": STRING,
        "type": "object",
        "properties": {"data": {"type": "string", "description": "URDF XML"}},
        "required": ["data"],
    }


FOXGLOVE_SCHEMAS = {
    SCENE_UPDATE: scene_update_schema,
    FRAME_TRANSFORMS: frame_transforms_schema,
    STRING: string_schema,
}


def schema_bytes(name: str) -> bytes:
    """The JSON Schema of ``name``, UTF-8 encoded, for the MCAP Schema record."""
    return json.dumps(FOXGLOVE_SCHEMAS[name](), separators=(",", ":")).encode()
