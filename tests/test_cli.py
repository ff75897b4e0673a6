"""`ecmp-viz sets` per DESIGN.md contract 1, and bad input: exit 2, one stderr line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ecmp_viz import cli
from ecmp_viz.geometry import polygon as P

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "assets" / "scenarios"


def run(argv, capsys):
    rc = cli.main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def test_sets_contract_on_every_bundled_scenario(capsys):
    for path in sorted(SCENARIOS.glob("*.json")):
        rc, out, err = run(["sets", str(path)], capsys)
        assert rc == 0, err
        d = json.loads(out)
        assert set(d) == {
            "polygons",
            "unbounded",
            "dcm_halfplane",
            "e_z",
            "tau_c",
            "snapped",
            "unknown",
        }
        assert isinstance(d["snapped"], bool) and not any(d["unknown"].values())
        assert set(d["polygons"]) == {
            "cop",
            "friction",
            "torsion_upper",
            "torsion_lower",
            "feasible",
            "recovering",
        }
        for k, v in d["polygons"].items():
            if v is None:
                assert k == "recovering"
                continue
            pts = np.array(v).reshape(-1, 2)
            if len(pts) >= 3:
                assert P.area(pts) > 0, f"{path.name}:{k} not counter-clockwise"
        has_dcm = "dcm" in json.loads(path.read_text())
        assert (d["dcm_halfplane"] is not None) == has_dcm
        assert (d["polygons"]["recovering"] is not None) == has_dcm


def test_sets_list_of_scenarios_and_qp(tmp_path, capsys):
    one = json.loads((SCENARIOS / "single_support.json").read_text())
    two = dict(one, e_z=-0.2)
    f = tmp_path / "two.json"
    f.write_text(json.dumps([one, two]))
    rc, out, _ = run(["sets", str(f)], capsys)
    res = json.loads(out)
    assert rc == 0 and isinstance(res, list) and len(res) == 2
    assert P.area(np.array(res[1]["polygons"]["friction"])) > P.area(
        np.array(res[0]["polygons"]["friction"])
    )
    rc, out, _ = run(
        ["sets", str(SCENARIOS / "single_support.json"), "--method", "qp", "--directions", "12"],
        capsys,
    )
    qp = json.loads(out)
    exact = res[0]
    assert rc == 0
    # The QP hull is an inner approximation: every vertex on or inside the exact set.
    for v in qp["polygons"]["feasible"]:
        assert P.contains(np.array(exact["polygons"]["feasible"]), np.array(v), tol=1e-5)


@pytest.mark.parametrize(
    ("mutate", "needle"),
    [
        (lambda d: d["contacts"][0].__setitem__("mu", -0.3), "contacts[0].mu"),
        (lambda d: d["contacts"][0].__setitem__("half_length_x", 0.0), "contacts[0].half_length_x"),
        (lambda d: d["contacts"][0].__setitem__("rpy", "flat"), "contacts[0].rpy"),
        (lambda d: d.__setitem__("mass", "heavy"), "mass"),
        (lambda d: d.__setitem__("com", [0, 0]), "com"),
        (lambda d: d.__setitem__("constraints", ["cop", "slip"]), "constraints"),
        (lambda d: d.pop("delta_z"), "delta_z"),
        (lambda d: d.__setitem__("colour", "red"), "colour"),
        (
            lambda d: d["contacts"].append(
                {
                    "type": "point",
                    "name": "h",
                    "position": [0, 0, 1],
                    "normal": [1, 0, 0],
                    "f_n_min": 9,
                    "f_n_max": 1,
                }
            ),
            "contacts[1].f_n_min",
        ),
        (
            lambda d: (
                d["contacts"][0].update(rotation=[[1, 0, 0], [0, 1, 0], [0, 0, 2]], rpy=None)
                or d["contacts"][0].pop("rpy")
            ),
            "contacts[0].rotation",
        ),
    ],
)
def test_bad_scenarios_exit_2_with_one_line_naming_the_field(tmp_path, capsys, mutate, needle):
    d = json.loads((SCENARIOS / "single_support.json").read_text())
    mutate(d)
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(d))
    rc, out, err = run(["sets", str(f)], capsys)
    assert rc == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "bad.json" in lines[0]


def test_bad_files_and_usage(tmp_path, capsys):
    (tmp_path / "junk.json").write_text("{not json")
    for argv, needle in [
        (["sets", str(tmp_path / "missing.json")], "no such file"),
        (["sets", str(tmp_path / "junk.json")], "invalid JSON"),
        (["sets", str(SCENARIOS / "single_support.json"), "--method", "magic"], "--method"),
        (["sets", str(SCENARIOS / "single_support.json"), "--directions", "2"], "--directions"),
        (["frobnicate"], "frobnicate"),
    ]:
        rc, _, err = run(argv, capsys)
        assert rc == 2 and len(err.strip().splitlines()) == 1 and needle in err


def test_infeasible_scenario_prints_empty_polygons(tmp_path, capsys):
    d = json.loads((SCENARIOS / "single_support.json").read_text())
    d["e_z"] = 2.0  # above the CoM
    f = tmp_path / "high.json"
    f.write_text(json.dumps(d))
    rc, out, _ = run(["sets", str(f)], capsys)
    assert rc == 0 and json.loads(out)["polygons"]["feasible"] == []


def test_console_script_runs_as_a_process():
    r = subprocess.run(
        [sys.executable, "-m", "ecmp_viz.cli", "sets", str(SCENARIOS / "double_support.json")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["polygons"]["cop"]


def test_recover_contract_and_analytic_values(tmp_path, capsys):
    d = json.loads((SCENARIOS / "double_support.json").read_text())
    b = np.sqrt(d["delta_z"] / 9.81)
    for dxi, phase in ((0.01, "nominal"), (0.05, "ankle_saturated"), (0.15, "hip_height")):
        d["dcm"] = [dxi, 0.0, 0.9]
        f = tmp_path / "s.json"
        f.write_text(json.dumps(d))
        rc, out, err = run(["recover", str(f)], capsys)
        assert rc == 0, err
        r = json.loads(out)
        assert set(r) == {"e_nom", "e_ankle", "e_cmd", "vdot", "phase"}
        # eq. 63 and V̇_nom = −k_nom |Δξ|², V̇_hhv = −k_hhv |Δξ|² (eq. 68)
        np.testing.assert_allclose(r["e_nom"], [(1 + b * d["k_nom"]) * dxi, 0.0], atol=1e-12)
        assert r["vdot"]["nom"] == pytest.approx(-d["k_nom"] * dxi**2)
        assert r["vdot"]["hhv"] == pytest.approx(-d["k_hhv"] * dxi**2)
        assert r["phase"] == phase
        assert r["vdot"]["cmd"] < 0
        if phase == "nominal":
            np.testing.assert_allclose(r["e_cmd"], r["e_nom"], atol=1e-9)
        else:  # the ankle eCMP is on the feet's hull edge x = 0.095 (flat, τ_c = 0)
            assert r["e_ankle"][0] == pytest.approx(0.095, abs=1e-6)
    d.pop("k_nom")
    f.write_text(json.dumps(d))
    rc, _, err = run(["recover", str(f)], capsys)
    assert rc == 2 and "k_nom" in err
