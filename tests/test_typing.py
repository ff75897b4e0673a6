"""The modules that type-check cleanly stay clean (mypy, the project's [tool.mypy] settings).

The list grows as modules are cleaned up; viser- and mujoco-facing code
(server/, ecmp_viz/sim) is not in it yet: their third-party stubs are
incomplete.
"""

from __future__ import annotations

from pathlib import Path

import pytest

api = pytest.importorskip("mypy.api")

ROOT = Path(__file__).resolve().parents[1]
CLEAN = (
    "ecmp_viz/geometry",
    "ecmp_viz/analysis",
    "ecmp_viz/figures",
    "ecmp_viz/model",
    "ecmp_viz/scenario.py",
    "ecmp_viz/cli.py",
    "ecmp_viz/errors.py",
    "loaders",
)


def test_clean_modules_type_check(tmp_path):
    out, err, status = api.run(
        [
            "--config-file",
            str(ROOT / "pyproject.toml"),
            "--follow-imports=silent",  # report only the listed modules' own errors
            "--cache-dir",
            str(tmp_path / "mypy-cache"),
            *(str(ROOT / p) for p in CLEAN),
        ]
    )
    assert status == 0, out + err
