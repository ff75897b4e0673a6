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
