"""Channels that Foxglove (and Lichtblick) draw: the 3D scene and the robot's links.

All JSON (message encoding ``json``) with Foxglove's JSON Schemas
(:mod:`loaders.foxglove_schemas`, schema encoding ``jsonschema``):

- ``/robot_description`` (``std_msgs/String``): the URDF text, once (the 3D
  panel's URDF layer reads it from this topic);
- ``/tf`` (``foxglove.FrameTransforms``): world → root link, and parent → child
  link of every URDF joint, at every frame;
- ``/foxglove/markers`` (``foxglove.SceneUpdate``): CoM, DCM, desired DCM and
  eCMPs, contacts, push, a label (phase, limiting constraint);
- ``/foxglove/sets`` (analysis only): the eCMP sets at their section heights;
- ``/foxglove/cones`` (analysis only): the analytic 3D cones of frames with one
  surface contact.

Link transforms come from the log's robot model (``meta.model_path`` relative
to ``assets/``, the log's folder, or absolute; or ``meta.model_xml``) through
pinocchio forward kinematics of the logged base pose and joints. An MJCF model
has no URDF for Foxglove: its bodies are published as world → body transforms.
Scenes: :mod:`loaders.foxglove_scene`; schemas: :mod:`loaders.foxglove_schemas`.
"""

from __future__ import annotations

import json
import tempfile
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ecmp_viz.errors import EcmpVizError
from ecmp_viz.geometry.frame import Frame as GeometryFrame
from ecmp_viz.scenario import scenario_from_dict
from loaders._robot import RobotModel
from loaders.errors import LoaderError, LogWarning
from loaders.foxglove_scene import (
    WORLD,
    cones_scene,
    markers,
    points_xyz,
    quat_xyzw,
    sets_scene,
    stamp,
)
from loaders.foxglove_schemas import FRAME_TRANSFORMS, SCENE_UPDATE, STRING, schema_bytes
from loaders.frames import LogFrame, parse_frame
from loaders.schema import LogMeta

TOPIC_ROBOT_DESCRIPTION = "/robot_description"
TOPIC_TF = "/tf"
TOPIC_MARKERS = "/foxglove/markers"
TOPIC_SETS = "/foxglove/sets"
TOPIC_CONES = "/foxglove/cones"
ASSETS = Path(__file__).resolve().parents[1] / "assets"
#: Foxglove's compact JSON without NaN; the messages are trees built here (no cycles to
#: check for, which costs the encoder ~15 %)
_JSON = json.JSONEncoder(separators=(",", ":"), allow_nan=False, check_circular=False)

# --------------------------------------------------------------------------- robot links


def _urdf_tree(urdf: str) -> tuple[str, list[tuple[str, str]]]:
    """(root link, [(parent link, child link) per joint]) of a URDF text."""
    root = ET.fromstring(urdf)
    edges = []
    for j in root.iter("joint"):
        parent, child = j.find("parent"), j.find("child")
        if parent is not None and child is not None:
            edges.append((str(parent.get("link")), str(child.get("link"))))
    children = {c for _, c in edges}
    roots = [n for n in (lk.get("name") for lk in root.iter("link")) if n and n not in children]
    if len(roots) != 1:
        raise ValueError(f"the URDF has {len(roots)} root links, expected 1")
    return roots[0], edges


def resolve_model(meta: LogMeta, log_path: str | Path | None) -> Path | None:
    """The model file a log names: absolute, relative to ``assets/`` or to the log's folder."""
    if not meta.model_path:
        return None
    p = Path(meta.model_path)
    cands = [p] if p.is_absolute() else [ASSETS / p]
    if log_path is not None and not p.is_absolute():
        cands.append(Path(log_path).resolve().parent / p)
    return next((c for c in cands if c.is_file()), None)


class LinkTransforms:
    """The robot's links as Foxglove transforms, from the logged base pose and joints.

    Use :meth:`for_log`; ``reason`` says why a log has none (no model, joints missing).

    Attributes:
        urdf: the URDF text (None for an MJCF model).
        edges: (parent frame, child frame) of every published transform.
    """

    def __init__(self, robot: RobotModel, joint_index: np.ndarray, urdf: str | None) -> None:
        self.robot = robot
        self.urdf = urdf
        self._joint_index = joint_index
        if urdf is not None:
            root, edges = _urdf_tree(urdf)
            self.edges = [(WORLD, root), *edges]
        else:
            names = [f.name for f in robot.model.frames if f.type == pin.FrameType.BODY]
            self.edges = [(WORLD, n) for n in names]
        self._fid = {
            n: robot.frame_id(n, "foxglove links") for e in self.edges for n in e if n != WORLD
        }

    @classmethod
    def for_log(
        cls, meta: LogMeta, log_path: str | Path | None
    ) -> tuple[LinkTransforms | None, str]:
        """(transforms, "") or (None, why not)."""
        if meta.model_format == "none":
            return None, "the log names no robot model"
        path = resolve_model(meta, log_path)
        try:
            with tempfile.TemporaryDirectory() as tmp:
                if path is None and meta.model_xml:
                    path = Path(tmp) / (
                        "model.urdf" if meta.model_format == "urdf" else "model.xml"
                    )
                    path.write_text(meta.model_xml, encoding="utf-8")
                if path is None:
                    return None, f"robot model {meta.model_path!r} not found"
                robot = RobotModel(path)
                urdf = path.read_text(encoding="utf-8") if robot.format == "urdf" else None
            pos = {n: i for i, n in enumerate(meta.joint_names)}
            missing = [n for n in robot.joint_names if n not in pos]
            if missing:
                return None, f"joints {missing[:5]} of the model are not in the log"
            return cls(robot, np.array([pos[n] for n in robot.joint_names], int), urdf), ""
        except (LoaderError, ValueError, ET.ParseError) as e:
            return None, f"robot model: {' '.join(str(e).split())}"

    def transforms(self, t_ns: int, lf: LogFrame) -> list[dict[str, Any]]:
        """One ``foxglove.FrameTransform`` per edge at this frame (pinocchio forward kinematics)."""
        st = lf.state
        r = self.robot
        q = r.configuration(
            st.base_position_m, st.base_quat_wxyz, st.joint_positions[self._joint_index]
        )
        pin.framesForwardKinematics(r.model, r.data, q)
        oMf = r.data.oMf
        poses = []
        for parent, child in self.edges:
            M = oMf[self._fid[child]]
            poses.append(M if parent == WORLD else oMf[self._fid[parent]].actInv(M))
        ts = stamp(t_ns)
        return [
            {
                "timestamp": ts,
                "parent_frame_id": parent,
                "child_frame_id": child,
                "translation": p,
                "rotation": quat_xyzw(M.rotation),
            }
            for (parent, child), M, p in zip(
                self.edges, poses, points_xyz([M.translation for M in poses])
            )
        ]


# --------------------------------------------------------------------------- writing


class FoxgloveChannels:
    """Registers the Foxglove channels on an ``mcap.writer.Writer`` and writes their messages.

    Args:
        writer: the (started) MCAP writer of the output file.
        meta: the log's metadata (robot model, joint names).
        log_path: the log (resolves a relative model path).
        analysis: also the set and cone channels (analysis.mcap).
    """

    def __init__(
        self, writer: Any, meta: LogMeta, log_path: str | Path | None, *, analysis: bool = False
    ) -> None:
        self._w = writer
        self.meta = meta
        self._path = str(log_path) if log_path is not None else "<log>"
        self.links, self.note = LinkTransforms.for_log(meta, log_path)
        topics = [(TOPIC_MARKERS, SCENE_UPDATE)]
        if self.links is not None:
            topics.append((TOPIC_TF, FRAME_TRANSFORMS))
            if self.links.urdf is not None:
                topics.append((TOPIC_ROBOT_DESCRIPTION, STRING))
        if analysis:
            topics += [(TOPIC_SETS, SCENE_UPDATE), (TOPIC_CONES, SCENE_UPDATE)]
        sids = {
            n: writer.register_schema(n, "jsonschema", schema_bytes(n))
            for n in dict.fromkeys(s for _, s in topics)  # ids in a fixed order
        }
        self._ch = {t: writer.register_channel(t, "json", sids[s], {}) for t, s in topics}
        self._started = False
        #: Messages left out because they held a non-finite number.
        self.skipped = 0

    def _add(self, topic: str, t_ns: int, msg: Mapping[str, Any]) -> None:
        try:  # Foxglove's JSON has no NaN: a message holding one is left out and counted
            data = _JSON.encode(msg).encode()
        except ValueError:
            self.skipped += 1
            return
        self._w.add_message(self._ch[topic], log_time=int(t_ns), data=data, publish_time=int(t_ns))

    def start(self, t_ns: int) -> None:
        """Write the robot description (once, at the first time)."""
        if not self._started and TOPIC_ROBOT_DESCRIPTION in self._ch and self.links is not None:
            self._add(TOPIC_ROBOT_DESCRIPTION, t_ns, {"data": self.links.urdf})
        self._started = True

    def write_frame(
        self,
        lf: LogFrame,
        record: Mapping[str, Any] | None = None,
        frame: GeometryFrame | None = None,
    ) -> None:
        """The messages of one frame (``record``/``frame``: the analysis' record and geometry)."""
        t = lf.log_time_ns
        self.start(t)
        if not lf.is_finite:
            return  # NaN poses have no Foxglove form; the frame is skipped like in the analysis
        if self.links is not None:
            self._add(TOPIC_TF, t, {"transforms": self.links.transforms(t, lf)})
        self._add(TOPIC_MARKERS, t, markers(t, lf, record))
        if record is not None and TOPIC_SETS in self._ch:
            # the ankle set's e_z (the law's, else the commanded): where the analysis cut it
            z_cmd = lf.controller.ankle_section().e_z if lf.controller is not None else None
            self._add(TOPIC_SETS, t, sets_scene(t, record, z_cmd))
            self._add(TOPIC_CONES, t, cones_scene(t, frame))

    def write_rendered(self, t_ns: int, rendered: Sequence[tuple[str, str]], index: int) -> None:
        """The messages of one tick given as the writer's rendered JSON (topic, text) pairs."""
        msgs = {topic: json.loads(s) for topic, s in rendered}
        self.write_frame(parse_frame(self._path, index, t_ns, msgs, len(self.meta.joint_names)))


class AnalysisFoxglove:
    """The Foxglove channels of an analysis.mcap, fed from the analysed log.

    Args:
        writer: the analysis.mcap writer.
        source: the analysed log (its frames give the robot pose and markers).
    """

    def __init__(self, writer: Any, source: str | Path) -> None:
        from loaders.reader import LogReader  # the reader imports the writer's schema only

        with warnings.catch_warnings():  # the analysis has reported the log's warnings
            warnings.simplefilter("ignore", LogWarning)
            self._log = LogReader(source, lazy=True)  # frames matched by time, not index
        self._times = np.asarray(self._log.times_ns, np.int64)
        self.channels = FoxgloveChannels(writer, self._log.meta, source, analysis=True)

    def write(self, record: Mapping[str, Any]) -> None:
        """The Foxglove messages of one /ecmp/analysis record (matched by ``t_ns``)."""
        t = int(record["t_ns"])
        i = int(np.searchsorted(self._times, t))
        if i >= len(self._times) or self._times[i] != t:
            return
        try:
            lf = self._log.frame(i)
        except LoaderError:  # a damaged chunk found now (lazy reader): no scene for it
            return
        geom = None
        if sum(c.active for c in lf.contacts) == 1:  # only cones_scene reads it: one contact
            try:
                geom = scenario_from_dict(lf.scenario_dict(self._log.meta), "foxglove").frame
            except EcmpVizError:
                pass
        self.channels.write_frame(lf, record, geom)

    def close(self) -> None:
        """Close the source log."""
        self._log.close()


def foxglove_for_analysis(writer: Any, source: str | Path) -> AnalysisFoxglove | None:
    """The Foxglove channels of an analysis.mcap, or None when the source log cannot be read
    (the analysis itself then still has ``/ecmp/analysis``)."""
    try:
        return AnalysisFoxglove(writer, source)
    except (LoaderError, OSError):
        return None
