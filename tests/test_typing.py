"""The modules that type-check cleanly stay clean (mypy, the project's [tool.mypy] settings).

The list grows as modules are cleaned up; viser-facing code (server/) is not
in it yet: its third-party stubs are incomplete.
"""

from __future__ import annotations

from pathlib import Path

import pytest

api = pytest.importorskip("mypy.api")

ROOT = Path(__file__).resolve().parents[1]
CLEAN = (
    "ecmp_viz/geometry",
    "ecmp_viz/analysis",
    "ecmp_viz/model",
    "ecmp_viz/scenario.py",
    "ecmp_viz/cli.py",
    "ecmp_viz/errors.py",
    "loaders",
    "ecmp_viz/sim",
    "ecmp_viz/control/state.py",
    "ecmp_viz/control/law.py",
    "ecmp_viz/control/setup.py",
    "ecmp_viz/control/controller.py",
    "ecmp_viz/control/scheduler.py",
    "ecmp_viz/control/step_adjust.py",
    "ecmp_viz/control/step_trigger.py",
    "ecmp_viz/control/balance_law.py",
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
