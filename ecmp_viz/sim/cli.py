"""``ecmp-viz simulate NAME [--strategies LIST] [--push F,DIR,DUR,START] [--duration S] --out LOG``.

DESIGN.md contract 1. Runs the scenario with the push-recovery law (walking and
stepping scenarios with :class:`ecmp_viz.sim.walking.WalkingSimulation`), writes
the MCAP log (every tick, 1 kHz) and prints one JSON line with the outcome::

    {"scenario": ..., "strategies": [...], "recovered": bool, "fell": bool,
     "max_dcm_error_m": x, "final_dcm_error_m": x, "settle_time_s": x | null,
     "max_slip_m": x, "max_tilt_deg": x, "qp_failures": n, "push": {...} | null,
     "duration_s": x, "frames": n, "log": "path", "wall_s": x, "rtf": x}

Bad option values raise :class:`SimulateOptionError` (an ``EcmpVizError``)
whose one-line message names the option; the CLI turns it into exit code 2.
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

from ecmp_viz.errors import EcmpVizError
from ecmp_viz.wbc.qp import Strategies, WbcInputError


class SimulateOptionError(EcmpVizError, ValueError):
    """A ``simulate`` option has a bad value (the message names the option)."""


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
        if not all(math.isfinite(x) for x in (push.peak_N, push.direction_deg, push.duration_s)):
            raise SimulateOptionError(f"--push {push_text!r}: values must be finite")
        cfg = replace(cfg, push=push)
    duration = getattr(args, "duration", None)
    if duration is not None:
        d = float(duration)
        if not (math.isfinite(d) and 0.0 < d <= 3600.0):
            raise SimulateOptionError(f"--duration: must be in (0, 3600] s, got {duration!r}")
        cfg = replace(cfg, duration_s=d)
    return cfg


def simulate_command(args: Any, write_log: Callable[..., int]) -> int:
    """Run, log and report one simulation (``ecmp-viz simulate``); returns 0.

    Args:
        args: the parsed options (name, strategies, push, duration, out).
        write_log: ``write_log(record, path) -> frames`` (``loaders.sim_log.write_log``;
            passed in so that ``ecmp_viz`` does not import the log format).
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

    from ecmp_viz.sim.metrics import outcome, walk_outcome
    from ecmp_viz.sim.walking import simulation_for

    t0 = time.perf_counter()
    rec = simulation_for(cfg).run()
    try:
        frames = write_log(rec, path)
    except OSError as exc:
        raise SimulateOptionError(f"--out {out!r}: cannot write ({exc.strerror})") from None
    wall = time.perf_counter() - t0
    # walking / stepping: slip per contact interval, DCM error < 2 cm over the last 0.3 s
    out_ = walk_outcome(rec) if cfg.walk is not None else outcome(rec)
    print(json.dumps(summary(rec, out_, str(path), frames, wall)))
    sys.stdout.flush()
    return 0


def summary(rec: dict, out, log: str, frames: int, wall_s: float) -> dict:  # noqa: ANN001
    """The one-line JSON outcome of a run."""
    meta = rec["meta"]
    dur = len(rec["time_ns"]) * meta["timestep_s"]
    s = meta["strategies"]
    return {
        "scenario": meta["scenario"],
        "strategies": ["ankle", *(k for k in ("hip", "height", "step") if s[k])],
        "recovered": out.recovered,
        "fell": out.fell,
        "max_dcm_error_m": round(out.max_dcm_error_m, 6),
        "final_dcm_error_m": round(out.final_dcm_error_m, 6),
        "settle_time_s": out.settle_time_s,
        "max_slip_m": round(out.max_slip_m, 6),
        "max_tilt_deg": round(math.degrees(out.max_tilt_rad), 4),
        "qp_failures": out.qp_failures,
        "push": meta["push"],
        "duration_s": dur,
        "frames": frames,
        "log": log,
        "wall_s": round(wall_s, 3),
        "rtf": round(dur / wall_s, 3) if wall_s > 0 else None,
    }
