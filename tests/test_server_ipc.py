"""server.ipc: the live pipe's tagged JSON carries our data and nothing else."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ecmp_viz.geometry.contacts import SurfaceContact
from ecmp_viz.wbc.qp import Strategies
from server import ipc
from server.live_runner import LiveStats


def test_values_and_dataclasses_round_trip():
    c = SurfaceContact("left_foot", np.array([0.0, 0.1, 0.0]), np.eye(3), 0.1, 0.05, 0.4, 0.0)
    msg = (
        "snap",
        {"joints": {"knee": 0.3}, "com": np.array([0.1, -0.2, 0.9]), "n": np.int64(3)},
        LiveStats(sim_s=1.5, chunks=4),
        [c, Path("/tmp/a.mcap"), None, float("nan"), frozenset({"hip"}), {1: "one"}],
        Strategies(),
    )
    back = ipc.decode(ipc.encode(msg))
    assert back[0] == "snap" and isinstance(back, tuple)
    np.testing.assert_array_equal(back[1]["com"], msg[1]["com"])
    assert back[1]["com"].dtype == np.float64 and back[1]["n"] == 3
    assert back[2] == msg[2] and back[4] == msg[4]
    c2 = back[3][0]
    assert type(c2) is SurfaceContact and c2.name == "left_foot"
    np.testing.assert_array_equal(c2.position, c.position)
    np.testing.assert_array_equal(c2.R_world_contact, c.R_world_contact)
    assert back[3][1] == Path("/tmp/a.mcap") and back[3][2] is None and np.isnan(back[3][3])
    assert back[3][4] == frozenset({"hip"}) and back[3][5] == {1: "one"}


@pytest.mark.parametrize(
    "raw",
    [
        {"__dc__": "os:system", "fields": {}},  # not a module of ours
        {"__dc__": "subprocess:Popen", "fields": {}},
        {"__dc__": "ecmp_viz.never_imported:X", "fields": {}},  # never imports what it names
        {"__dc__": "server.ipc:MessageError", "fields": {}},  # not a dataclass
        {"__error__": "server.live_runner:LiveStats", "args": {"__tuple__": []}, "state": {}},
        {"__dc__": "server.live_runner:LiveStats", "fields": {"sim_s": 1.0}},  # fields missing
        {"__nd__": ["a"], "dtype": "|O", "shape": [1]},  # object arrays
        {"__nd__": [1, 2, 3], "dtype": "<f8", "shape": [2]},  # wrong shape
    ],
)
def test_hostile_messages_are_refused(raw):
    with pytest.raises(ipc.MessageError):
        ipc.decode(json.dumps(raw).encode())


def test_garbage_and_unsendable_values():
    for data in (b"\xff\xfe", b"{", b"[" * 100_000):
        with pytest.raises(ipc.MessageError):
            ipc.decode(data)
    with pytest.raises(ipc.MessageError):
        ipc.encode(object())
    with pytest.raises(ipc.MessageError):
        ipc.encode(np.array(["text"]))
