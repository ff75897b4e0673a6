"""``ecmp-viz simulate`` (DESIGN.md contract 1): options, one JSON line, a readable log."""

from __future__ import annotations

import json
from types import SimpleNamespace

import pytest

from ecmp_viz.errors import EcmpVizError
from ecmp_viz.pipeline.sim_log import LiveLog
from ecmp_viz.sim.cli import SimulateOptionError, build_config, simulate_command
from loaders.reader import LogReader


def _args(**kw):
    base = {"name": "stand", "strategies": "all", "push": None, "duration": None, "out": "x.mcap"}
    base.update(kw)
    return SimpleNamespace(**base)


@pytest.mark.parametrize(
    ("kw", "option"),
    [
        ({"name": "nope"}, "NAME"),
        ({"name": "walk"}, "NAME"),
        ({"strategies": "ankle,fly"}, "--strategies"),
        ({"strategies": ""}, "--strategies"),
        ({"push": "100,180"}, "--push"),
        ({"push": "-5,180,0.1,0.2"}, "--push"),
        ({"push": "a,b,c,d"}, "--push"),
        ({"duration": 0.0}, "--duration"),
        ({"duration": float("nan")}, "--duration"),
    ],
)
def test_bad_options_name_the_option(kw, option):
    with pytest.raises(SimulateOptionError) as exc:
        build_config(_args(**kw))
    msg = str(exc.value)
    assert isinstance(exc.value, EcmpVizError) and "\n" not in msg and msg.startswith(option)


def test_strategy_lists_map_onto_the_switches():
    hip = build_config(_args(strategies="ankle,hip")).strategies
    assert (hip.hip, hip.height, hip.step, hip.hhv) == (True, False, False, True)
    hhv = build_config(_args(strategies="hhv")).strategies
    assert (hhv.hip, hhv.height, hhv.step) == (True, True, False)
    ankle = build_config(_args(strategies="ankle")).strategies
    assert not ankle.hhv and ankle.names == ("ankle",)
    cfg = build_config(_args(name="roller-board", push="300,90,0.1,0.4", duration=1.5))
    assert cfg.push.body == "roller_board" and cfg.push.direction_deg == 90.0
    assert cfg.duration_s == 1.5


def test_simulate_prints_one_json_line_and_writes_the_log(tmp_path, capsys):
    out = tmp_path / "run.mcap"
    args = _args(push="150,180,0.2,0.1", duration=0.4, out=str(out), strategies="ankle")
    assert simulate_command(args, LiveLog) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 1
    res = json.loads(lines[0])
    assert res["scenario"] == "stand" and res["strategies"] == ["ankle"]
    assert res["frames"] == 400 and res["fell"] is False and res["push"]["peak_N"] == 150.0
    with LogReader(out) as log:
        assert len(log) == 400
        assert log.meta.tags["strategies"] == "ankle" and log.meta.gains["k_nom"] == 4.0
        pushed = [f for f in log.iter_frames(100, 300) if f.disturbance is not None]
        assert pushed and all(f.disturbance.force_N[0] < 0 for f in pushed)


def test_out_folder_must_exist(tmp_path):
    with pytest.raises(SimulateOptionError, match="^--out"):
        simulate_command(_args(out=str(tmp_path / "missing" / "x.mcap")), LiveLog)
