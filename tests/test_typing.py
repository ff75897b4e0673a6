"""The whole package type-checks cleanly (mypy, the project's [tool.mypy] settings).

ecmp_viz, server and loaders, every module. Where a third-party library's types are
wrong the line carries a targeted ``# type: ignore[code]``: viser declares
``GuiInputHandle.value``'s setter apart from its getter (mypy reads the property as
read-only, ``[misc]``) and types GUI callbacks as returning None (our lambdas return
what they call, ``[type-var]``, ``[func-returns-value]``).
"""

from __future__ import annotations

from pathlib import Path

from mypy import api  # a dev dependency: missing, the suite fails rather than skips

ROOT = Path(__file__).resolve().parents[1]
CLEAN = ("ecmp_viz", "server", "loaders")


def test_the_package_type_checks(tmp_path):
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
