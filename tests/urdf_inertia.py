"""Mass and CoM of a URDF link's subtree, read from the XML (not through pinocchio).

An independent reference for the importer's "links below the sensor frame"
(``loaders._robot.RobotModel.mass_below`` / ``com_below``), at the zero
configuration: each link's ``<inertial>`` mass and origin, carried through the
child joints' ``<origin>`` (xyz, rpy).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ecmp_viz.spatial import rotation_from_rpy


def _origin(el) -> tuple[np.ndarray, np.ndarray]:
    o = el.find("origin")
    xyz = [float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
    rpy = [float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
    return np.array(xyz), rotation_from_rpy(*rpy)


def subtree_mass_com(urdf: str | Path, link: str) -> tuple[float, np.ndarray]:
    """(mass [kg], CoM [m] in ``link``'s frame) of ``link`` and every link after it,
    all joints at zero."""
    root = ET.parse(urdf).getroot()
    links = {ln.get("name"): ln for ln in root.findall("link")}
    children: dict[str, list] = {}
    for j in root.findall("joint"):
        children.setdefault(j.find("parent").get("link"), []).append(j)
    total, moment = 0.0, np.zeros(3)
    stack = [(link, np.zeros(3), np.eye(3))]
    while stack:
        name, p, R = stack.pop()
        inertial = links[name].find("inertial")
        if inertial is not None and inertial.find("mass") is not None:
            m = float(inertial.find("mass").get("value"))
            c, _ = _origin(inertial)
            total += m
            moment += m * (p + R @ c)
        for j in children.get(name, []):
            pj, Rj = _origin(j)
            stack.append((j.find("child").get("link"), p + R @ pj, R @ Rj))
    return total, moment / total if total > 0 else np.zeros(3)
