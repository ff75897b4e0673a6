"""Shared standard cases (STYLE.md item 9): built once, used across test files.

Also the fixtures every server/browser test module shares (``shots``, ``gui_server``);
the helpers behind them, and the browser ones, live in tests/helpers.py.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers import quiet_viser_server, shots_dir

from ecmp_viz.geometry.contacts import PointContact, SurfaceContact
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.spatial import rotation_from_rpy

MASS = 79.2
HX, HY = 0.095, 0.0475
DZ = 0.9


def foot(name: str, pos, rpy=(0.0, 0.0, 0.0), mu: float = 0.4, **kw) -> SurfaceContact:
    return SurfaceContact(name, np.array(pos, float), rotation_from_rpy(*rpy), HX, HY, mu, **kw)


def hand() -> PointContact:
    """Experiment #4's right hand on the bar (push 35 N along -x onto the robot, pull 5 N)."""
    return PointContact("right_hand", [0.3, -0.6, 1.1], [-1.0, 0.0, 0.0], -5.0, 35.0, None, 35.0)


def frame(contacts, com=(0.0, 0.0, 0.9), e_z=0.0, tau_c=(0.0, 0.0, 0.0), **kw) -> Frame:
    return Frame.from_delta_z(
        MASS,
        np.array(com, float),
        DZ,
        e_z=e_z,
        tau_c=np.array(tau_c, float),
        contacts=tuple(contacts),
        **kw,
    )


@pytest.fixture
def single_support() -> Frame:
    return frame([foot("left", (0.0, 0.1, 0.0))], com=(0.01, 0.09, 0.9))


@pytest.fixture
def double_support() -> Frame:
    return frame([foot("left", (0.0, 0.1, 0.0)), foot("right", (0.0, -0.1, 0.0))])


@pytest.fixture
def tilted_feet() -> Frame:
    """Non-coplanar feet: the left one on a 12° wedge, the right one rolled 5°."""
    return frame(
        [
            foot("left", (0.02, 0.1, 0.03), (0.0, -0.21, 0.1)),
            foot("right", (0.0, -0.1, 0.0), (0.09, 0.0, -0.05)),
        ],
        tau_c=(3.0, -6.0, 2.0),
        e_z=-0.1,
    )


@pytest.fixture
def hand_contact() -> Frame:
    return frame([foot("left", (0.0, 0.1, 0.0)), foot("right", (0.0, -0.1, 0.0)), hand()])


def random_single_frame(rng: np.random.Generator, mu_range=(0.6, 1.0), tilt=0.3) -> Frame:
    """A random single-contact frame: tilted foot anywhere, CoM above it, τ_c, e_z."""
    c = SurfaceContact(
        "foot",
        rng.uniform(-0.3, 0.3, 3),
        rotation_from_rpy(*rng.uniform(-tilt, tilt, 3)),
        rng.uniform(0.05, 0.12),
        rng.uniform(0.03, 0.07),
        rng.uniform(*mu_range),
    )
    com = c.position + np.r_[rng.uniform(-0.05, 0.05, 2), rng.uniform(0.7, 1.0)]
    return frame(
        [c], com=com, e_z=c.position[2] + rng.uniform(-0.4, 0.1), tau_c=rng.uniform(-20, 20, 3)
    )


# ------------------------------------------------------- server and browser tests
@pytest.fixture(scope="module")
def shots(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The module's screenshot folder: ``ECMP_VIZ_SHOTS`` when set, else a tmp dir."""
    return shots_dir(tmp_path_factory)


@pytest.fixture(scope="module")
def gui_server() -> Iterator[Any]:
    """A bare viser server for the module (no app): for GUI panels built on it directly."""
    with quiet_viser_server() as s:
        yield s
