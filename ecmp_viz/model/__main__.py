"""Regenerate ``assets/toro/toro.urdf`` and ``assets/toro/toro.xml``.

Usage: ``python -m ecmp_viz.model [OUT_DIR]`` (default: the repository's assets/toro).
"""

from __future__ import annotations

import sys
from pathlib import Path

from ecmp_viz.model.export import write_assets
from ecmp_viz.model.toro import toro_description


def main(argv: list[str] | None = None) -> int:
    """Write both model files and print their paths."""
    args = sys.argv[1:] if argv is None else argv
    out = Path(args[0]) if args else Path(__file__).resolve().parents[2] / "assets" / "toro"
    for path in write_assets(toro_description(), out):
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
