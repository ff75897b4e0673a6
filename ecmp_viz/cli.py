"""The ``ecmp-viz`` command line (DESIGN.md contract 1).

Errors on every command: exit code 2 and one line on stderr naming the field,
file or frame that is wrong; no traceback.
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
from collections.abc import Sequence
from typing import Any

from ecmp_viz.errors import EcmpVizError


class CliError(Exception):
    """A usage error reported as one stderr line with exit code 2."""


def _cmd_sets(args: argparse.Namespace) -> int:
    from ecmp_viz.geometry.sets import compute_sets
    from ecmp_viz.scenario import load_scenarios

    if args.directions < 3:
        raise CliError(f"--directions: must be >= 3, got {args.directions}")
    from ecmp_viz.errors import SolverError

    scenarios, is_list = load_scenarios(args.scenario)
    out = []
    for i, s in enumerate(scenarios):
        try:  # only --method qp raises here (the exact method flags "unknown" instead)
            sets = compute_sets(
                s.frame, constraints=s.constraints, method=args.method, directions=args.directions
            )
        except SolverError as exc:
            raise CliError(f"{args.scenario}{f'[{i}]' if is_list else ''}: {exc}") from None
        out.append(sets.to_json())
    json.dump(out if is_list else out[0], sys.stdout)
    sys.stdout.write("\n")
    return 0


def _cmd_recover(args: argparse.Namespace) -> int:
    try:
        from ecmp_viz.control.recovery import recover_scenario
    except ImportError:
        raise CliError("recover: the push-recovery law is not available in this build") from None
    from ecmp_viz.scenario import load_scenarios

    scenarios, is_list = load_scenarios(args.scenario)
    out = [recover_scenario(s, source=args.scenario) for s in scenarios]
    json.dump(out if is_list else out[0], sys.stdout)
    sys.stdout.write("\n")
    return 0


def _cmd_serve(args: argparse.Namespace) -> int:
    try:
        from server.app import serve
    except ImportError as exc:
        raise CliError(f"serve: the viewer cannot start ({exc})") from None
    return int(
        serve(
            log=args.log,
            host=args.host,
            port=args.port,
            out_dir=args.out,
            allow_origins=args.allow_origin,
            token=not args.no_token,
        )
        or 0
    )


def _cmd_simulate(args: argparse.Namespace) -> int:
    try:
        from ecmp_viz.sim.cli import simulate_command
        from loaders.sim_log import write_log
    except ImportError as exc:
        raise CliError(f"simulate: the simulation is not available ({exc})") from None
    if getattr(args, "foxglove", False):
        write_log = functools.partial(write_log, foxglove=True)
    return int(simulate_command(args, write_log) or 0)


def _cmd_analyze(args: argparse.Namespace) -> int:
    try:
        from loaders.analyze import analyze_command
    except ImportError as exc:
        raise CliError(f"analyze: the analysis is not available ({exc})") from None
    return int(analyze_command(args) or 0)


def _run_import(fn: Any, *args: Any, **kwargs: Any) -> int:
    """Run an importer; its warnings become one stderr line each and a JSON list."""
    import warnings

    from loaders.errors import LogWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", LogWarning)
        warnings.simplefilter("ignore", RuntimeWarning)
        out = fn(*args, **kwargs)
    msgs = [" ".join(str(w.message).split()) for w in caught if issubclass(w.category, LogWarning)]
    for m in msgs:
        print(f"ecmp-viz: warning: {m}", file=sys.stderr)
    print(json.dumps({"out": str(out), "warnings": msgs}))
    return 0


def _cmd_import_ros2(args: argparse.Namespace) -> int:
    from loaders.ros2 import import_ros2_bag

    return _run_import(import_ros2_bag, args.bag, args.mapping, args.out)


def _cmd_import_rollout(args: argparse.Namespace) -> int:
    from loaders.rollout import import_rollout, load_feet_file

    doc = load_feet_file(args.feet)
    opts = doc.get("options", {})
    return _run_import(
        import_rollout,
        args.rollout,
        args.model,
        args.out,
        feet=doc["feet"],
        delta_z_m=args.delta_z if args.delta_z is not None else opts.get("delta_z_m"),
        force_threshold_N=opts.get("force_threshold_N"),
        force_scale=opts.get("force_scale", 1.0),
        rename=doc.get("joints", {}).get("rename"),
        quaternion_order=args.quat_order or opts.get("quaternion_order"),
        tags=doc.get("tags"),
    )


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise CliError(message)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="ecmp-viz", description="Feasible eCMP sets and push recovery (3D-DCM).")
    sub = p.add_subparsers(dest="command", parser_class=_Parser)

    s = sub.add_parser("serve", help="serve the viewer (default: the bundled demo)")
    s.add_argument("log", nargs="?", default=None, help="an MCAP log to play")
    s.add_argument("--host", default="127.0.0.1")
    s.add_argument("--port", type=int, default=8080)
    s.add_argument("--out", default=None, help="folder for live recordings and screenshots")
    s.add_argument(
        "--allow-origin",
        action="append",
        default=[],
        metavar="ORIGIN",
        help="also accept the websocket from pages of ORIGIN (scheme://host[:port]; repeatable)",
    )
    s.add_argument(
        "--no-token",
        action="store_true",
        help="do not require the access token on a non-loopback --host (unsafe)",
    )
    s.set_defaults(func=_cmd_serve)

    s = sub.add_parser("sets", help="print the eCMP sets of a scenario as JSON")
    s.add_argument("scenario", help="scenario JSON (one object or a list)")
    s.add_argument("--method", choices=("exact", "qp"), default="exact")
    s.add_argument("--directions", type=int, default=72, help="directions for --method qp")
    s.set_defaults(func=_cmd_sets)

    s = sub.add_parser("recover", help="run the push-recovery law on one frame")
    s.add_argument("scenario")
    s.set_defaults(func=_cmd_recover)

    s = sub.add_parser("simulate", help="simulate a paper scenario and log it to MCAP")
    s.add_argument("name")
    s.add_argument("--strategies", default="all")
    s.add_argument("--push", default=None, help="F_N,DIR_DEG,DUR_S,START_S")
    s.add_argument("--duration", type=float, default=None)
    s.add_argument("--out", required=True)
    s.add_argument(
        "--foxglove",
        action="store_true",
        help="also write the channels Foxglove draws (robot links, CoM/DCM/eCMP markers)",
    )
    s.set_defaults(func=_cmd_simulate)

    s = sub.add_parser("analyze", help="analyse MCAP logs (one, several, or directories)")
    s.add_argument("log", nargs="+", help="log files and/or directories of *.mcap")
    s.add_argument("--out", required=True)
    s.add_argument(
        "--rate",
        type=float,
        default=100.0,
        help="rate of the set computations [Hz]; 0 = every frame",
    )
    s.add_argument(
        "--executor",
        choices=("local", "ray"),
        default="local",
        help="several logs: a local process pool, or a Ray cluster",
    )
    s.add_argument("--ray-address", dest="ray_address", default=None)
    s.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    s.set_defaults(func=_cmd_analyze)

    s = sub.add_parser(
        "import-ros2",
        help="convert a ROS 2 bag (directory, .mcap, .db3, .zstd) into an ecmp-viz log",
    )
    s.add_argument("bag")
    s.add_argument("--mapping", required=True, help="TOML naming topics, URDF and feet")
    s.add_argument("--out", required=True)
    s.set_defaults(func=_cmd_import_ros2)

    s = sub.add_parser("import-rollout", help="convert an RL rollout (qpos/qvel .npz or MCAP)")
    s.add_argument("rollout")
    s.add_argument("--model", required=True, help="the robot's URDF or MJCF")
    s.add_argument("--feet", required=True, help="TOML: [feet] name = {frame = 'link', ...}")
    s.add_argument("--delta-z", type=float, default=None, dest="delta_z")
    s.add_argument(
        "--quat-order",
        choices=("wxyz", "xyzw"),
        default=None,
        dest="quat_order",
        help="order of qpos[:, 3:7] (default wxyz, MuJoCo's; checked for plausibility)",
    )
    s.add_argument("--out", required=True)
    s.set_defaults(func=_cmd_import_rollout)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ecmp-viz`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv:
        argv = ["serve"]
    try:
        args = build_parser().parse_args(argv)
        if getattr(args, "func", None) is None:
            raise CliError("missing command; see ecmp-viz --help")
        return int(args.func(args))
    except (CliError, EcmpVizError) as exc:
        msg = " ".join(str(exc).split())
        print(f"ecmp-viz: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
