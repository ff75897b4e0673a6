"""``ecmp-viz figures --out DIR [--quick] [--only N,...]``: the paper's figures regenerated.

One registry entry per paper figure: where its data come from (the bundled
scenarios, a demo log, the sweep result, or a new run) and the function that
draws it. :func:`build_figures` draws them, writes PNG + SVG per figure and
``index.html`` (:mod:`ecmp_viz.figures.index`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ecmp_viz.errors import EcmpVizError
from ecmp_viz.figures import cones, experiments, sets_figs, sweep, walking
from ecmp_viz.figures.common import FigureResult, Skipped, save
from ecmp_viz.figures.data import LogSeries, Sources

#: The new walking run: simulated seconds (the push starts at 4.9 s) and log stride.
WALK_RUN_S = {"quick": 6.6, "full": 8.0}


class FigureOptionError(EcmpVizError, ValueError):
    """A bad ``--only`` list (names the option and the value)."""


@dataclass(frozen=True)
class Spec:
    """One paper figure: its number, data source and drawing function.

    ``source``: ``"assets"``, ``"sweep"``, ``"demo:<file>"`` or ``"run:<scenario>"``.
    """

    number: int
    source: str
    draw: Callable[[Any], Any]


REGISTRY: tuple[Spec, ...] = (
    Spec(2, "assets", cones.fig2),
    Spec(3, "assets", cones.fig3),
    Spec(4, "assets", cones.fig4),
    Spec(5, "assets", cones.fig5),
    Spec(6, "assets", cones.fig6),
    Spec(8, "assets", sets_figs.fig8),
    Spec(9, "assets", sets_figs.fig9),
    Spec(10, "assets", cones.fig10),
    Spec(11, "run:walk-push", walking.fig11),
    Spec(12, "assets", sets_figs.fig12),
    Spec(14, "demo:balance-push.mcap", experiments.fig14),
    Spec(15, "demo:balance-push.mcap", experiments.fig15),
    Spec(16, "assets", sets_figs.fig16),
    Spec(17, "run:walk-push", walking.fig17),
    Spec(18, "sweep", sweep.fig18),
    Spec(20, "demo:balance-push.mcap", experiments.fig20),
    Spec(21, "demo:balance-push.mcap", experiments.fig21),
    Spec(22, "demo:balance-push.mcap", experiments.fig22),
    Spec(23, "demo:balance-push.mcap", experiments.fig23),
    Spec(24, "demo:balance-push.mcap", experiments.fig24),
    Spec(25, "demo:balance-push.mcap", experiments.fig25),
    Spec(27, "demo:roller-board.mcap", experiments.fig27),
    Spec(28, "demo:roller-board.mcap", experiments.fig28),
    Spec(29, "demo:roller-board.mcap", experiments.fig29),
    Spec(30, "demo:roller-board.mcap", experiments.fig30),
    Spec(32, "run:walk-push", walking.fig32),
    Spec(33, "run:walk-push", walking.fig33),
    Spec(34, "run:walk-push", walking.fig34),
    Spec(35, "run:walk-push", walking.fig35),
    Spec(36, "run:walk-push", walking.fig36),
    Spec(38, "demo:multi-contact.mcap", experiments.fig38),
)
NUMBERS = tuple(s.number for s in REGISTRY)
#: Paper figures with data or geometry that are not drawn, and why.
NOT_REPRODUCED = {
    1: "the relations diagram of the 3D-DCM points (no data)",
    7: "neither its caption nor a mention survive in the text extraction (not in issue 15's list)",
    13: "the architecture diagram (no data)",
    19: "snapshots (photos) of the real robot",
    26: "snapshots (photos) of the real robot",
    31: "snapshots (photos) of the real robot",
    37: "snapshots (photos) of the real robot",
}


def parse_only(text: str | None) -> tuple[int, ...]:
    """``--only 2,9,20`` → (2, 9, 20); None → every figure of the registry."""
    if text is None:
        return NUMBERS
    out = []
    for part in text.split(","):
        try:
            n = int(part)
        except ValueError:
            raise FigureOptionError(f"--only {text!r}: {part!r} is not a figure number") from None
        if n not in NUMBERS:
            valid = ", ".join(map(str, NUMBERS))
            raise FigureOptionError(f"--only {text!r}: no figure {n} (valid: {valid})")
        out.append(n)
    return tuple(dict.fromkeys(out))


def build_figures(
    sources: Sources,
    out: Path,
    quick: bool = False,
    only: Sequence[int] | None = None,
    log: Callable[[str], None] | None = None,
) -> tuple[list[FigureResult], list[Skipped], dict[str, float]]:
    """Draw the figures; returns (results, skipped, seconds per data source).

    A figure whose data cannot be made (no simulation available, a log that lacks a
    field) is skipped with its reason, never drawn from made-up data.
    """
    out.mkdir(parents=True, exist_ok=True)
    wanted = set(NUMBERS if only is None else only)
    specs = [s for s in REGISTRY if s.number in wanted]
    logs: dict[str, LogSeries | Exception] = {}
    timings: dict[str, float] = {}
    results: list[FigureResult] = []
    skipped: list[Skipped] = []

    def data_for(source: str) -> Any:
        if source == "assets":
            return sources.assets
        if source == "sweep":
            return sources.sweep_json
        if source not in logs:
            t0 = time.perf_counter()
            try:
                logs[source] = _load(source, sources, out, quick)
            except (EcmpVizError, OSError, ValueError) as exc:
                logs[source] = exc
            timings[source] = time.perf_counter() - t0
        got = logs[source]
        if isinstance(got, Exception):
            raise got
        return got

    for spec in specs:
        key = f"fig{spec.number:02d}"
        try:
            data = data_for(spec.source)
            t0 = time.perf_counter()  # the figure's own time (data loading is in timings)
            fig, caption = spec.draw(data)
        except (EcmpVizError, OSError, ValueError) as exc:
            skipped.append(Skipped(spec.number, " ".join(str(exc).split())))
            continue
        files = save(fig, out, key)
        results.append(FigureResult(spec.number, key, caption, files, time.perf_counter() - t0))
        if log is not None:
            log(f"{key}: {results[-1].seconds:.1f} s")
    from ecmp_viz.figures.index import write_index

    write_index(out, results, skipped, NOT_REPRODUCED, timings, quick)
    return results, skipped, timings


def _load(source: str, sources: Sources, out: Path, quick: bool) -> LogSeries:
    kind, _, name = source.partition(":")
    if kind == "demo":
        return sources.load_log(sources.assets / "demo" / name)
    if kind == "run":
        if sources.simulate is None:
            raise FigureOptionError(f"{name}: needs a new simulation run, which is not available")
        runs = out / "runs"
        runs.mkdir(exist_ok=True)
        path = sources.simulate(
            name, WALK_RUN_S["quick" if quick else "full"], runs / f"{name}.mcap"
        )
        return sources.load_log(path)
    raise ValueError(f"unknown figure source {source!r}")
