"""``ecmp-viz simulate NAME [--strategies LIST] [--push F,DIR,DUR,START] [--duration S] --out LOG``.

DESIGN.md contract 1. Runs the scenario with the push-recovery law (walking and
stepping scenarios with the gait scheduler of :mod:`ecmp_viz.control.scheduler`), streams
the MCAP log while it runs (every tick, 1 kHz; a killed run leaves a log that
is valid up to its last complete chunk, 1000 ticks at most are lost) and prints
one JSON line with the outcome::

    {"scenario": ..., "strategies": [...], "recovered": bool, "fell": bool,
     "fall_time_s": x | null, "fall_rule": "body_contact" | "com_height" | "trunk_tilt" | null,
     "max_dcm_error_m": x, "final_dcm_error_m": x, "settle_time_s": x | null,
     "max_slip_m": x, "max_tilt_deg": x, "qp_failures": n, "qp_held": n,
     "push": {...} | null,
     "duration_s": x, "frames": n, "log": "path", "wall_s": x, "rtf": x,
     "diverged": {"t_s": x, "reason": "..."} | null}

``fall_rule``: ``body_contact`` (a body but the end effectors touched the world, MuJoCo's
contacts) or the pose criterion (``com_height`` / ``trunk_tilt``) of the autopsy's fall
rule (:func:`ecmp_viz.analysis.autopsy.fall_verdict`: a run of the pose condition that
lasts to the end of the run or during which the end effectors carry less than half of
m (g + z̈); a deep posture the robot comes back from is no fall).

``qp_failures`` counts the ticks whose whole-body QP failed, ``qp_held`` those of
them that held the last solution (:mod:`ecmp_viz.wbc.hold`) instead of falling
back to gravity compensation.

A run whose state diverges (:class:`ecmp_viz.sim.runner.Divergence`) stops
there; its log and outcome cover the ticks before, ``diverged`` says when and
why, ``recovered`` is false, and one warning line goes to stderr (exit code 0:
the run and its log are the result).

Bad option values raise :class:`SimulateOptionError` (an ``EcmpVizError``)
whose one-line message names the option; the CLI turns it into exit code 2.
Pushes are bounded (:data:`MAX_PUSH_N`, :data:`MAX_PUSH_DURATION_S`,
:data:`MAX_PUSH_START_S`): beyond them MuJoCo's state explodes within a tick,
which is no experiment.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ecmp_viz.errors import EcmpVizError
from ecmp_viz.wbc.qp import Strategies, WbcInputError


class SimulateOptionError(EcmpVizError, ValueError):
    """A ``simulate`` option has a bad value (the message names the option)."""


#: Largest ``--push`` peak force [N]: 20 kN, about 26 body weights of the 79 kg robot.
MAX_PUSH_N = 2e4
#: Longest push [s].
MAX_PUSH_DURATION_S = 10.0
#: Latest push start [s] (the longest run, see ``--duration``).
MAX_PUSH_START_S = 3600.0
#: Shortest ``--duration`` [s] (10 ticks of 1 ms).
MIN_DURATION_S = 0.01


def _strategies(text: Any) -> Strategies:
    try:
        return Strategies.parse("all" if text is None else str(text))
    except WbcInputError as exc:
        raise SimulateOptionError(str(exc)) from None


def build_config(args: Any):  # noqa: ANN201 - ScenarioConfig (lazy mujoco import)
    """The scenario config for parsed CLI args (see the module docstring)."""
    from ecmp_viz.sim.runner import SCENARIOS, ScenarioNotFoundError, scenario
    from ecmp_viz.sim.world import Push, WorldConfigError

    name = str(args.name)
    try:
        cfg = scenario(name)
    except ScenarioNotFoundError:
        raise SimulateOptionError(
            f"NAME: unknown scenario {name!r}; valid: {', '.join(sorted(SCENARIOS))}"
        ) from None
    cfg = replace(cfg, strategies=_strategies(getattr(args, "strategies", None)))
    push_text = getattr(args, "push", None)
    if push_text is not None:
        body = cfg.push.body if cfg.push is not None else "pelvis"
        try:
            push = Push.from_cli(str(push_text), body=body)
        except WorldConfigError as exc:
            msg = str(exc)
            if not msg.startswith("--push"):
                msg = f"--push {push_text!r}: {msg}"
            raise SimulateOptionError(msg) from None
        vals = (push.peak_N, push.direction_deg, push.duration_s, push.start_s)
        if not all(math.isfinite(x) for x in vals):
            raise SimulateOptionError(f"--push {push_text!r}: values must be finite")
        for what, x, hi, unit in (
            ("peak force", push.peak_N, MAX_PUSH_N, "N"),
            ("duration", push.duration_s, MAX_PUSH_DURATION_S, "s"),
            ("start", push.start_s, MAX_PUSH_START_S, "s"),
        ):
            if x > hi:
                raise SimulateOptionError(
                    f"--push {push_text!r}: {what} {x:g} {unit} is above the limit {hi:g} {unit}"
                )
        cfg = replace(cfg, push=push)
    duration = getattr(args, "duration", None)
    if duration is not None:
        d = float(duration)
        if not (math.isfinite(d) and MIN_DURATION_S <= d <= 3600.0):
            raise SimulateOptionError(
                f"--duration: must be in [{MIN_DURATION_S:g}, 3600] s, got {duration!r}"
            )
        cfg = replace(cfg, duration_s=d)
    return cfg


def simulate_command(args: Any, live_log: Callable[..., Any]) -> int:
    """Run, log and report one simulation (``ecmp-viz simulate``); returns 0.

    Args:
        args: the parsed options (name, strategies, push, duration, out).
        live_log: ``live_log(sim, path)`` -> a ``tick_hook`` with ``finish()``
            (:class:`ecmp_viz.pipeline.sim_log.LiveLog`; passed in so that ``ecmp_viz`` does
            not import the log format). It writes each tick as the run goes.
    """
    out = getattr(args, "out", None)
    if not out:
        raise SimulateOptionError("--out: a log path is required")
    path = Path(out)
    if path.exists() and path.is_dir():
        raise SimulateOptionError(f"--out {out!r}: is a directory")
    if not path.parent.exists():
        raise SimulateOptionError(f"--out {out!r}: folder {str(path.parent)!r} does not exist")
    cfg = build_config(args)

    import mujoco

    from ecmp_viz.sim.metrics import outcome, walk_outcome
    from ecmp_viz.sim.simulation import Simulation

    t0 = time.perf_counter()
    sim = Simulation(cfg)
    try:
        log = live_log(sim, path)
    except OSError as exc:
        raise SimulateOptionError(f"--out {out!r}: cannot write ({exc.strerror})") from None
    # MuJoCo prints its instability warning itself; the divergence is reported below
    mujoco.set_mju_user_warning(lambda _msg: None)
    try:
        rec = sim.run(tick_hook=log)
    finally:
        log.finish()  # also on Ctrl-C or an error: what was written stays a valid log
    wall = time.perf_counter() - t0
    frames = len(rec["time_ns"])
    div = sim.diverged
    if div is not None:
        print(
            f"ecmp-viz: warning: the simulation diverged at t = {div.t_s:.3f} s ({div.reason}); "
            f"{frames} ticks before it are in {out}",
            file=sys.stderr,
        )
    if frames == 0:
        out_ = None
    else:
        # walking / stepping: slip per contact interval, DCM error < 2 cm over the last 0.3 s
        out_ = walk_outcome(rec) if cfg.walk is not None else outcome(rec)
    print(json.dumps(summary(rec, out_, str(path), frames, wall, div), allow_nan=False))
    sys.stdout.flush()
    return 0


def summary(rec: dict, out, log: str, frames: int, wall_s: float, diverged=None) -> dict:  # noqa: ANN001
    """The one-line JSON outcome of a run (``out``: None when no tick was recorded)."""
    meta = rec["meta"]
    dur = len(rec["time_ns"]) * meta["timestep_s"]
    s = meta["strategies"]
    res = {
        "scenario": meta["scenario"],
        "strategies": ["ankle", *(k for k in ("hip", "height", "step") if s[k])],
        "recovered": bool(out is not None and out.recovered and diverged is None),
        "fell": None if out is None else out.fell,
        "fall_time_s": None if out is None else out.fall_time_s,
        "fall_rule": None if out is None else out.fall_rule,
        "max_dcm_error_m": None if out is None else round(out.max_dcm_error_m, 6),
        "final_dcm_error_m": None if out is None else round(out.final_dcm_error_m, 6),
        "settle_time_s": None if out is None else out.settle_time_s,
        "max_slip_m": None if out is None else round(out.max_slip_m, 6),
        "max_tilt_deg": None if out is None else round(math.degrees(out.max_tilt_rad), 4),
        "qp_failures": 0 if out is None else out.qp_failures,
        "qp_held": int(np.count_nonzero(rec["qp_held"])) if "qp_held" in rec else 0,
        "push": meta["push"],
        "duration_s": dur,
        "frames": frames,
        "log": log,
        "wall_s": round(wall_s, 3),
        "rtf": round(dur / wall_s, 3) if wall_s > 0 else None,
        "diverged": None if diverged is None else {"t_s": diverged.t_s, "reason": diverged.reason},
    }
    finite = lambda v: not (isinstance(v, float) and not math.isfinite(v))  # noqa: E731
    return {k: (v if finite(v) else None) for k, v in res.items()}
