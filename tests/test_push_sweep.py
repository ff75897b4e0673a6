"""benchmarks/push_sweep.py (Simulation #1) end to end: 2 directions × 2 variants, coarse
bisection, two worker processes; JSON document, bisection invariants, the polar plot."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]


def test_two_direction_two_variant_sweep(tmp_path):
    out = tmp_path / "sweep"
    cmd = [
        sys.executable,
        str(ROOT / "benchmarks" / "push_sweep.py"),
        "--directions",
        "2",
        "--variants",
        "ankle,all",
        "--workers",
        "2",
        "--resolution",
        "10",
        "--guess",
        "15",
        "--out",
        str(out),
    ]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    doc = json.loads((out / "push_sweep.json").read_text())
    assert set(doc["variants"]) == {"ankle", "all"}
    for name, v in doc["variants"].items():
        assert v["directions_deg"] == [0.0, 180.0], name
        assert len(v["max_impulse_Ns"]) == 2
        assert v["mean_Ns"] == np.round(np.mean(v["max_impulse_Ns"]), 3)
    for cell in doc["cells"]:
        trials = cell["trials"]
        best = cell["max_impulse_Ns"]
        # bisection invariants: the answer was tried and recovered (or is 0), every tried
        # impulse above it failed, and a failure lies within the resolution above it
        ok = [t["impulse_Ns"] for t in trials if t["recovered"]]
        bad = [t["impulse_Ns"] for t in trials if not t["recovered"]]
        assert best == 0.0 or round(best, 4) in ok, cell
        assert bad and min(b for b in bad if b > best) - best <= 10.0 + 1e-9, cell
        assert all(b > best for b in bad), cell
    # the shape the paper reports (coarse here): all strategies recover at least ankle's push
    a, w = doc["variants"]["ankle"]["max_impulse_Ns"], doc["variants"]["all"]["max_impulse_Ns"]
    assert all(x >= y for x, y in zip(w, a, strict=True)), (a, w)
    img = Image.open(out / "push_sweep.png")
    assert img.size == (640, 640)
    px = np.asarray(img.convert("RGB"))
    assert (np.abs(px.astype(int) - (148, 103, 189)).sum(axis=2) < 10).sum() > 100  # "all" drawn
    assert (out / "push_sweep.svg").read_text().startswith("<svg")
    assert "mean" in r.stdout


def test_only_option_rejects_bad_lists(tmp_path):
    for bad in ("abc", ",", "nan"):
        r = subprocess.run(
            [
                sys.executable,
                str(ROOT / "benchmarks" / "push_sweep.py"),
                "--only",
                bad,
                "--out",
                str(tmp_path / "o"),
            ],
            capture_output=True,
            text=True,
            timeout=120,
            cwd=ROOT,
        )
        assert r.returncode != 0 and "--only" in r.stderr, (bad, r.stderr[-300:])
        assert not (tmp_path / "o" / "push_sweep.json").exists()
