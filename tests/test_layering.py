"""DESIGN.md layering: `import ecmp_viz` (and its non-sim modules) never imports viser or mujoco."""

from __future__ import annotations

import subprocess
import sys

CODE = """
import sys, pkgutil, importlib, ecmp_viz
for m in pkgutil.walk_packages(ecmp_viz.__path__, 'ecmp_viz.'):
    if m.name.startswith('ecmp_viz.sim'):
        continue
    importlib.import_module(m.name)
bad = [n for n in ('viser', 'mujoco') if n in sys.modules]
print(','.join(bad))
"""


def test_ecmp_viz_imports_neither_viser_nor_mujoco():
    r = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == ""


def test_only_the_cli_entry_point_reaches_up_into_loaders_and_server():
    """DESIGN.md: loaders/ and server/ import ecmp_viz, not the other way round.

    ecmp_viz/cli.py, the console entry point, dispatches lazily to them.
    """
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "ecmp_viz"
    bad = []
    for f in root.rglob("*.py"):
        if f.name == "cli.py" and f.parent == root:
            continue
        for node in ast.walk(ast.parse(f.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for n in names:
                top = n.split(".")[0]
                if top in ("loaders", "server", "viser", "mcap") or (
                    top == "mujoco" and "sim" not in f.relative_to(root).parts
                ):
                    bad.append(f"{f.relative_to(root)}: {n}")
    assert bad == []
