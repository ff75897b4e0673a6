"""A simulated log's bar and roller board in playback (issue 14), against the MuJoCo world.

The log's metadata names its ``ecmp_viz.sim`` scenario (``tags.scenario``); the
viewer draws that world's props. The bar and the board's size and start are
checked against the compiled MuJoCo model of the same scenario (geom positions
and sizes of ``ecmp_viz/sim/world.py``, read from ``mujoco.MjModel``), the
board's later frames against the logged sole positions (the guided board
carries the feet).
"""

from __future__ import annotations

import socket
from pathlib import Path

import numpy as np
import pytest

from server.app import DEMO_DIR


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    from server.app import start

    a = start(port=_port(), out_dir=tmp_path_factory.mktemp("out"), robot=False)
    assert a.wait_idle(timeout=30)
    yield a
    a.stop()


def _model(scenario: str):
    import mujoco  # a required dependency: missing, the test fails

    from ecmp_viz.sim.runner import SCENARIOS
    from ecmp_viz.sim.world import build_world

    m = build_world(SCENARIOS[scenario].world)
    return mujoco, m


def _play(app, name: str):
    path = Path(DEMO_DIR) / name
    if not path.exists():
        pytest.skip(f"no {name} in assets/demo")
    session = app.play_file(path)
    assert app.wait_idle(timeout=60)
    return session


def test_multi_contact_log_draws_the_simulations_bar(app):
    _play(app, "multi-contact.mcap")
    props = app.default.props
    assert props.drawn == ["bar:sim"]
    mujoco, m = _model("multi-contact")
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "bar")
    (h,) = [h for h in props._handles]  # noqa: SLF001 - the one drawn node
    assert np.allclose(h.position, m.geom_pos[g], atol=1e-9)  # a world geom: pos is world
    assert h.radius == pytest.approx(m.geom_size[g][0])
    assert h.height == pytest.approx(2 * m.geom_size[g][1])
    app.close_playback()
    assert app.default.props.drawn == []  # the explorer's double_support: no props


def test_roller_board_log_draws_the_board_under_the_feet(app):
    session = _play(app, "roller-board.mcap")
    props = app.default.props
    assert props.drawn == ["board"]
    mujoco, m = _model("roller-board")
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "board_bottom")
    b = m.geom_bodyid[g]
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    board = props._board  # noqa: SLF001
    assert board is not None
    # size: the simulated board's box (half sizes in MuJoCo)
    assert np.allclose(board.dimensions, 2 * m.geom_size[g], atol=1e-9)
    # at the first frame: where the simulation starts the board (its body's centre)
    session.clock.seek_index(0)
    assert app.wait_idle(app.request_redraw(), timeout=30)
    assert np.allclose(board.position, d.xpos[b], atol=3e-3)
    # later: moved with the logged soles (the board carries the feet), top at the soles
    for i in (len(session.frames) // 2, len(session.frames) - 1):
        session.clock.seek_index(i)
        assert app.wait_idle(app.request_redraw(), timeout=30)
        soles = [c.position for c in session.frames[i].scenario.frame.contacts]
        mid = np.mean(soles, axis=0)
        assert np.allclose(board.position[:2], mid[:2], atol=1e-6)
        top = board.position[2] + 0.5 * board.dimensions[2]
        assert abs(top - min(p[2] for p in soles)) < 3e-3
    assert abs(board.position[0] - d.xpos[b][0]) > 0.3  # it did move (0.23 m/s)
    app.close_playback()


def test_a_log_of_a_world_without_props_draws_none(app):
    _play(app, "balance-push.mcap")
    assert app.default.props.drawn == []
    app.close_playback()
