"""The ``ecmp-viz`` command line (DESIGN.md contract 1).

Errors on every command: exit code 2 and one line on stderr naming the field,
file or frame that is wrong; no traceback. Option values are checked here,
once, before a command runs (:func:`_check_args`); stdout is strict JSON
(:func:`_print_json`: no ``NaN``/``Infinity``), and a closed stdout
(``ecmp-viz sets ... | head -c1``) ends the command quietly.
"""

from __future__ import annotations

import argparse
import functools
import ipaddress
import json
import math
import os
import socket
import sys
import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ecmp_viz.errors import EcmpVizError


class CliError(Exception):
    """A usage error reported as one stderr line with exit code 2."""


#: ``--directions`` of ``sets --method qp``: at least a triangle, at most one QP per 0.1°.
DIRECTIONS_RANGE = (3, 3600)
#: ``analyze --rate`` [Hz]: 0 (every frame) or in this range.
RATE_RANGE_HZ = (1e-6, 1e6)


def _print_json(obj: Any, what: str) -> None:
    """One line of strict JSON on stdout (a non-finite number is an error, not ``NaN``)."""
    try:
        text = json.dumps(obj, allow_nan=False)
    except ValueError:
        raise CliError(f"{what}: the result is not finite (NaN or infinity)") from None
    sys.stdout.write(text + "\n")
    sys.stdout.flush()


def _check_out_dir(opt: str, value: str) -> None:
    """Create the output folder now and probe it with a temporary file."""
    p = Path(value)
    if p.exists() and not p.is_dir():
        raise CliError(f"{opt} {value!r}: exists and is not a directory")
    try:
        p.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=p):
            pass
    except OSError as exc:
        raise CliError(f"{opt} {value!r}: not a writable directory ({exc.strerror})") from None


def _check_out_file(opt: str, value: str) -> None:
    """The output file's folder exists and a file can be created in it."""
    p = Path(value)
    if p.is_dir():
        raise CliError(f"{opt} {value!r}: is a directory")
    parent = p.parent
    if not parent.is_dir():
        raise CliError(f"{opt} {value!r}: folder {str(parent)!r} does not exist")
    try:
        if p.exists():
            with open(p, "ab"):
                pass
        else:
            with tempfile.TemporaryFile(dir=parent):
                pass
    except OSError as exc:
        raise CliError(f"{opt} {value!r}: not writable ({exc.strerror})") from None


def _check_host_port(host: str, port: int) -> None:
    """A valid port, and a host that parses (IP literal or host name) and can be bound now."""
    if not 0 <= port <= 65535:
        raise CliError(f"--port: must be in 0..65535, got {port}")
    try:
        ipaddress.ip_address(host)
    except ValueError:
        label = host.rstrip(".").split(".")
        if (
            not host
            or all(x.isdigit() for x in label)
            or not all(x and len(x) <= 63 and x.replace("-", "").isalnum() for x in label)
        ):
            raise CliError(f"--host: {host!r} is neither an IP address nor a host name") from None
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except (OSError, UnicodeError) as exc:
        raise CliError(f"--host {host!r}: cannot resolve ({exc})") from None
    family, kind, proto, _, addr = infos[0]
    with socket.socket(family, kind, proto) as s:
        try:
            s.bind(addr)
        except OSError as exc:
            raise CliError(f"--host {host!r} --port {port}: cannot bind ({exc.strerror})") from None


def _check_args(args: argparse.Namespace) -> None:
    """Range and path checks of the options (one place for every command)."""
    cmd = args.command
    if cmd == "sets":
        n_lo, n_hi = DIRECTIONS_RANGE
        if not n_lo <= args.directions <= n_hi:
            raise CliError(f"--directions: must be in {n_lo}..{n_hi}, got {args.directions}")
    elif cmd == "analyze":
        rate = args.rate
        lo, hi = RATE_RANGE_HZ
        if not (rate == 0 or (math.isfinite(rate) and lo <= rate <= hi)):
            raise CliError(f"--rate: must be 0 (every frame) or in [{lo:g}, {hi:g}] Hz, got {rate}")
        if args.workers is not None and not 1 <= args.workers <= 1024:
            raise CliError(f"--workers: must be in 1..1024, got {args.workers}")
        _check_out_dir("--out", args.out)
    elif cmd == "serve":
        _check_host_port(args.host, args.port)
        if args.out is not None:
            _check_out_dir("--out", args.out)
    elif cmd in ("simulate", "import-ros2", "import-rollout"):
        _check_out_file("--out", args.out)
    elif cmd == "figures":
        _check_out_dir("--out", args.out)


def _cmd_sets(args: argparse.Namespace) -> int:
    from ecmp_viz.errors import SolverError
    from ecmp_viz.geometry.sets import compute_sets
    from ecmp_viz.scenario import load_scenarios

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
    _print_json(out if is_list else out[0], f"sets {args.scenario}")
    return 0


def _cmd_recover(args: argparse.Namespace) -> int:
    try:
        from ecmp_viz.control.recovery import recover_scenario
    except ImportError:
        raise CliError("recover: the push-recovery law is not available in this build") from None
    from ecmp_viz.scenario import load_scenarios

    scenarios, is_list = load_scenarios(args.scenario)
    out = []
    for i, s in enumerate(scenarios):
        where = f"{args.scenario}: [{i}]" if is_list else args.scenario
        try:
            out.append(recover_scenario(s, source=where))
        except EcmpVizError as exc:
            if not is_list or f"[{i}]" in str(exc):
                raise
            raise CliError(f"{where}: {exc}") from None
    _print_json(out if is_list else out[0], f"recover {args.scenario}")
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
        from ecmp_viz.pipeline.sim_log import LiveLog
        from ecmp_viz.sim.cli import simulate_command
    except ImportError as exc:
        raise CliError(f"simulate: the simulation is not available ({exc})") from None
    live_log = functools.partial(LiveLog, foxglove=True) if args.foxglove else LiveLog
    return int(simulate_command(args, live_log) or 0)


def _cmd_analyze(args: argparse.Namespace) -> int:
    try:
        from ecmp_viz.pipeline.commands import analyze_command
    except ImportError as exc:
        raise CliError(f"analyze: the analysis is not available ({exc})") from None
    return int(analyze_command(args) or 0)


def _cmd_figures(args: argparse.Namespace) -> int:
    try:
        from ecmp_viz.figures.build import build_figures, parse_only
        from ecmp_viz.figures.data import Sources
        from ecmp_viz.pipeline.figure_logs import read_log_series, simulate_to_log
    except ImportError as exc:
        raise CliError(f"figures: not available ({exc})") from None
    import time

    only = parse_only(args.only)
    root = Path(__file__).resolve().parents[1]
    sources = Sources(
        assets=root / "assets",
        sweep_json=root / "benchmarks" / "results" / "push_sweep.json",
        load_log=read_log_series,
        simulate=simulate_to_log,
    )
    t0 = time.perf_counter()
    results, skipped, timings = build_figures(
        sources,
        Path(args.out),
        quick=args.quick,
        only=only,
        log=lambda m: print(f"ecmp-viz: {m}", file=sys.stderr),
    )
    for s in skipped:
        print(f"ecmp-viz: warning: figure {s.number} skipped: {s.reason}", file=sys.stderr)
    _print_json(
        {
            "out": str(Path(args.out) / "index.html"),
            "figures": [r.number for r in results],
            "skipped": {str(s.number): s.reason for s in skipped},
            "data_s": {k: round(v, 2) for k, v in timings.items()},
            "wall_s": round(time.perf_counter() - t0, 2),
        },
        "figures",
    )
    return 0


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
    _print_json({"out": str(out), "warnings": msgs}, "out")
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
        remove_weight_below=opts.get("remove_weight_below", True),
        rename=doc.get("joints", {}).get("rename"),
        quaternion_order=args.quat_order or opts.get("quaternion_order"),
        tags=doc.get("tags"),
    )


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise CliError(message)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="ecmp-viz",
        description="Feasible eCMP sets and push recovery (3D-DCM). Without a command "
        "(or with serve's options only, e.g. `ecmp-viz --port 8091`): serve the viewer.",
    )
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

    s = sub.add_parser("figures", help="regenerate the paper's figures (PNG + SVG, index.html)")
    s.add_argument("--out", required=True, help="output folder")
    s.add_argument("--quick", action="store_true", help="a shorter new walking run (< 5 min)")
    s.add_argument("--only", default=None, help="comma list of paper figure numbers")
    s.set_defaults(func=_cmd_figures)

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
    if not argv or (argv[0].startswith("-") and argv[0] not in ("-h", "--help")):
        argv = ["serve", *argv]  # bare ``ecmp-viz [serve's options]`` = ``ecmp-viz serve``
    try:
        with warnings.catch_warnings():
            # numeric warnings (overflow in a solver...) must not break the one-line
            # error contract: the checks at the edge report what is wrong instead
            warnings.simplefilter("ignore", RuntimeWarning)
            args = build_parser().parse_args(argv)
            if getattr(args, "func", None) is None:
                raise CliError("missing command; see ecmp-viz --help")
            _check_args(args)
            return int(args.func(args))
    except (CliError, EcmpVizError) as exc:
        msg = " ".join(str(exc).split())
        print(f"ecmp-viz: error: {msg}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the reader of stdout went away (``| head -c1``): stop quietly; point stdout
        # at devnull so the interpreter's final flush does not raise again
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError, AttributeError):  # stdout without a file descriptor
            pass
        return 0
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
