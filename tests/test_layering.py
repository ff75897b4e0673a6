"""DESIGN.md layering, as the import-linter contracts in pyproject.toml ([tool.importlinter]).

lint-imports reads every import statement of ecmp_viz, server and loaders (the lazy ones
inside functions too) and checks: the layers (cli > server > pipeline > loaders > sim >
analysis/control/wbc > scenario > geometry/model > errors/colors); server/ as the only
viser importer; mujoco only in ecmp_viz.sim and the MJCF adapter; MCAP only in loaders/ and
the pipeline; the controller, analysis and geometry free of the simulator, the viewer and
log I/O even through intermediate modules. The tests below add what a contract cannot
say: no module-level import cycle, and every package of ecmp_viz placed in a layer.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import grimp

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("ecmp_viz", "server", "loaders")

LINT = """
import sys
from importlinter.cli import lint_imports
sys.exit(lint_imports(config_filename="pyproject.toml", no_cache=True, no_logo=True))
"""


def _contracts() -> list[dict]:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]


def test_the_import_contracts_are_kept():
    # a fresh process in the checkout's root: its packages, not an installed copy, are read
    r = subprocess.run(
        [sys.executable, "-c", LINT], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stdout[-6000:] + r.stderr[-2000:]
    ids = {c["id"] for c in _contracts()}
    assert {"layers", "viser", "mujoco", "mcap", "core"} <= ids
    assert f"Contracts: {len(ids)} kept, 0 broken." in r.stdout


def test_every_ecmp_viz_package_is_in_a_layer():
    """A new subpackage or top-level module of ecmp_viz must be placed in the layers."""
    (layers,) = [c["layers"] for c in _contracts() if c["id"] == "layers"]
    placed = {m.strip() for layer in layers for m in layer.replace("|", ":").split(":")}
    pkg = ROOT / "ecmp_viz"
    children = {
        f"ecmp_viz.{p.stem}"
        for p in pkg.iterdir()
        if (p.is_dir() and (p / "__init__.py").exists())
        or (p.suffix == ".py" and p.stem not in ("__init__", "__main__"))
    }
    assert children - placed == set()
    assert placed - children - {"server", "loaders"} == set()  # no stale names


def _cycles(graph: grimp.ImportGraph) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    mods = sorted(m for m in graph.modules if m.split(".")[0] in PACKAGES)
    succ = {m: sorted(graph.find_modules_directly_imported_by(m)) for m in mods}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    for start in mods:
        if start in index:
            continue
        work = [(start, 0)]
        while work:
            v, i = work.pop()
            if i == 0:
                index[v] = low[v] = len(index)
                stack.append(v)
                on.add(v)
            nxt = succ.get(v, [])
            if i < len(nxt):
                work.append((v, i + 1))
                w = nxt[i]
                if w not in succ:
                    continue
                if w not in index:
                    work.append((w, 0))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[v])
    return out


def test_cycle_finder_finds_a_cycle():
    g = grimp.ImportGraph()
    for a, b in (("ecmp_viz.a", "ecmp_viz.b"), ("ecmp_viz.b", "ecmp_viz.c"), ("ecmp_viz.c", "ecmp_viz.a"),
                 ("ecmp_viz.c", "ecmp_viz.d")):  # fmt: skip
        g.add_import(importer=a, imported=b)
    assert _cycles(g) == [["ecmp_viz.a", "ecmp_viz.b", "ecmp_viz.c"]]


#: Known module cycles, each with its owner; remove an entry when it is broken.
KNOWN_CYCLES: list[list[str]] = []


def test_no_import_cycles():
    """No module-level import cycle in ecmp_viz, server, loaders (lazy imports count;
    imports under ``if TYPE_CHECKING:`` do not: they never run)."""
    sys.path.insert(0, str(ROOT))
    try:
        graph = grimp.build_graph(*PACKAGES, cache_dir=None, exclude_type_checking_imports=True)
    finally:
        sys.path.remove(str(ROOT))
    assert _cycles(graph) == KNOWN_CYCLES


def test_no_test_skips_when_a_project_module_or_required_dependency_breaks():
    """``pytest.importorskip`` only for optional extras (ray, the dev tools), never for
    the project's own packages or its [project.dependencies]: a broken one must fail."""
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    required = {"ecmp_viz", "server", "loaders", "mujoco", "rosbags", "pinocchio", "mcap"}
    required |= {d.split(">")[0].split("=")[0].split(";")[0].strip() for d in deps}
    bad = []
    for f in sorted((ROOT / "tests").glob("*.py")):
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if (
                isinstance(node, ast.Call)
                and ast.unparse(node.func).endswith("importorskip")
                and node.args
                and isinstance(node.args[0], ast.Constant)
                and str(node.args[0].value).split(".")[0] in required
            ):
                bad.append(f"{f.name}:{node.lineno} {node.args[0].value}")
    assert bad == []
