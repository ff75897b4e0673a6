"""Simulation #1's two recovery criteria on hand-built records (no simulation): the
paper's (no fall) accepts what ours (no slip, DCM error back under 2 cm) rejects, and
both reject a fall."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from synthetic import standing_record

from ecmp_viz.sim.metrics import fall, paper_outcome, walk_outcome

ROOT = Path(__file__).resolve().parents[1]


def test_a_slipping_robot_that_stands_passes_only_the_papers_criterion():
    rec = standing_record()
    rec["right_sole_pos"][500:, 0] = 0.02  # the stance foot slid 2 cm, the robot stands
    rec["dcm"][900:, 0] = 0.05  # and the DCM error is 5 cm at the end
    assert not walk_outcome(rec, 0.8).recovered
    assert paper_outcome(rec, until_s=1.0)
    assert fall(rec) == (None, None)


def test_a_fall_fails_both_criteria_and_is_timed():
    rec = standing_record()
    rec["other_contacts"][700:] = 1  # a knee touches the floor at 0.7 s
    assert not walk_outcome(rec, 0.8).recovered
    assert not paper_outcome(rec, until_s=1.0)
    t_fall, rule = fall(rec)
    assert rule == "body_contact" and abs(t_fall - 0.7) < 1e-9


def test_a_low_com_is_a_fall_for_the_papers_criterion_too():
    rec = standing_record()
    rec["com"][800:, 2] = 0.5  # the CoM at 0.53 of its initial 0.94 m: the pose rule
    assert not paper_outcome(rec, until_s=1.0)
    assert fall(rec)[1] == "com_height"


def test_a_run_stopped_early_or_diverged_is_a_fall():
    rec = standing_record()
    assert not paper_outcome(rec, until_s=1.5)  # the run ended at 1.0 s
    rec["dcm"][600:, 1] = 0.6  # |Δξ| 0.6 m > 0.5 m: counted as a fall
    assert not paper_outcome(rec, until_s=1.0)
    assert paper_outcome(rec, until_s=1.0, fall_dcm_m=0.7)


def test_criterion_option_rejects_unknown_values(tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            str(ROOT / "benchmarks" / "push_sweep.py"),
            "--criterion",
            "strict",
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert r.returncode != 0 and "--criterion" in r.stderr, r.stderr[-300:]
