"""``ecmp-viz figures``: end to end on a subset, each module's geometry against an
independent computation, the post-hoc recovery law against the logged one, CLI errors."""

from __future__ import annotations

import json
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from ecmp_viz import cli
from ecmp_viz.geometry import analytic
from ecmp_viz.geometry import polygon as P
from ecmp_viz.geometry.contacts import SurfaceContact

ROOT = Path(__file__).resolve().parents[1]
ASSETS = ROOT / "assets"
KINDS = ("cop", "friction", "torsion_upper", "torsion_lower")


def _hausdorff(a: np.ndarray, b: np.ndarray) -> float:
    return max(
        max(abs(P.signed_distance(p, b)) for p in a), max(abs(P.signed_distance(p, a)) for p in b)
    )


def _line_xy(ax, label: str) -> np.ndarray:
    """The vertices of the line drawn with ``label`` (the closing vertex dropped)."""
    for ln in ax.lines:
        if ln.get_label() == label:
            xy = np.asarray(ln.get_xydata(), float)
            return xy[:-1] if len(xy) > 1 and np.allclose(xy[0], xy[-1]) else xy
    raise AssertionError(f"no line labelled {label!r}: {[ln.get_label() for ln in ax.lines]}")


class _Tags(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.imgs: list[str] = []
        self.text: list[str] = []
        self.tags: set[str] = set()

    def handle_starttag(self, tag, attrs):
        self.tags.add(tag)
        if tag == "img":
            self.imgs.append(dict(attrs)["src"] or "")

    def handle_data(self, data):
        self.text.append(data)


# -- end to end ------------------------------------------------------------------------
def test_figures_command_on_a_subset_writes_png_svg_and_index(tmp_path, capsys):
    out = tmp_path / "figs"
    rc = cli.main(["figures", "--out", str(out), "--only", "4,9,18,22"])
    o, err = capsys.readouterr()
    assert rc == 0, err
    res = json.loads(o)
    assert res["figures"] == [4, 9, 18, 22] and res["skipped"] == {}
    for n in (4, 9, 18, 22):
        png, svg = out / f"fig{n:02d}.png", out / f"fig{n:02d}.svg"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000
        assert "<svg" in svg.read_text()[:2000]
    p = _Tags()
    p.feed((out / "index.html").read_text())
    assert sorted(p.imgs) == [f"fig{n:02d}.png" for n in (4, 9, 18, 22)]
    text = "".join(p.text)
    assert "Paper, figure 22." in text and "Time derivative of quadratic DCM error" in text
    assert "Reproduces fig. 9" in text and "TORO-like" in text
    assert "script" not in p.tags and "Not reproduced" in text


def test_index_escapes_every_string(tmp_path):
    from ecmp_viz.figures.common import FigureResult, Skipped
    from ecmp_viz.figures.index import write_index

    bad = "<img src=x onerror=alert(1)>"
    r = FigureResult(9, "fig09", bad, ("fig09.png", "fig09.svg"), 0.1)
    write_index(tmp_path, [r], [Skipped(34, bad)], {19: bad}, {bad: 1.0}, quick=True)
    p = _Tags()
    p.feed((tmp_path / "index.html").read_text())
    assert p.imgs == ["fig09.png"] and "".join(p.text).count(bad) == 4


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--only", "99"], "no figure 99"),
        (["--only", "2,x"], "'x' is not a figure number"),
        (["--only", "1"], "no figure 1"),
    ],
)
def test_figures_cli_errors_exit_2_with_one_line(tmp_path, capsys, argv, needle):
    rc = cli.main(["figures", "--out", str(tmp_path / "o"), *argv])
    _, err = capsys.readouterr()
    assert rc == 2 and err.count("\n") == 1 and needle in err and err.startswith("ecmp-viz: error:")


def test_figures_out_that_is_a_file_is_exit_2(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    rc = cli.main(["figures", "--out", str(f), "--only", "2"])
    _, err = capsys.readouterr()
    assert rc == 2 and err.count("\n") == 1 and "is not a directory" in err


def test_a_figure_whose_data_are_missing_is_skipped_with_its_reason(tmp_path):
    from ecmp_viz.figures.build import build_figures
    from ecmp_viz.figures.data import Sources
    from ecmp_viz.pipeline.figure_logs import read_log_series

    src = Sources(ASSETS, tmp_path / "missing.json", read_log_series, simulate=None)
    res, skipped, _ = build_figures(src, tmp_path, only=(18, 34))
    assert res == [] and {s.number for s in skipped} == {18, 34}
    why = {s.number: s.reason for s in skipped}
    assert "missing.json" in why[18] and "new simulation run" in why[34]


# -- geometry against independent computations -------------------------------------------
@pytest.mark.parametrize("tau", [np.zeros(3), np.array([20.0, 30.0, 10.0])])
@pytest.mark.parametrize("e_z", [0.0, -0.2])
def test_cone_sections_equal_the_analytic_sections(tau, e_z):
    """The exact sets the cone figures draw vs eqs. 52-55 (analytic.py), to 1e-7 m."""
    from ecmp_viz.figures import cones

    fr = cones.single_support(ASSETS).replace(tau_c=tau, e_z=e_z)
    for k in KINDS:
        ours, ref = cones.section(fr, k), analytic.analytic_section(fr, k)
        assert len(ours) >= 3 and _hausdorff(ours, ref) < 1e-7, k


@pytest.mark.parametrize("upper", [True, False])
def test_torsion_construction_planes_through_contact_and_friction_vertices(upper):
    """Fig. 4/5's claim: at τ_c = 0 each plane of eq. 36/37 passes through one contact
    vertex and one friction-pyramid vertex (1e-9 m); the set is the planes' intersection;
    τ_c moves each plane along its normal by (b²/m) τ_c·κ₂ / ‖n‖ (eq. 42's text)."""
    from ecmp_viz.figures import cones

    fr = cones.single_support(ASSETS)
    fr = fr.replace(com=fr.com + np.array([0.03, 0.02, 0.0]))
    c = fr.contacts[0]
    assert isinstance(c, SurfaceContact)
    corners = c.corners_world[:, :2]
    fv = cones.friction_vertices(fr)
    mt, h = c.mu_tilde, float(fr.com[2] - c.position[2])  # pyramid section: square ±μ~ h
    assert np.allclose(np.sort(np.abs(fv - fr.com[:2]), axis=0), mt * h, atol=1e-12)
    nxy, off = cones.plane_lines(fr, upper)
    for n, o in zip(nxy, off):
        d_c = np.abs(corners @ n - o) / np.linalg.norm(n)
        d_f = np.abs(fv @ n - o) / np.linalg.norm(n)
        assert (d_c < 1e-9).sum() == 1 and (d_f < 1e-9).sum() == 1
    # the set: the side of each line that holds the cone's interior (the CoM's side)
    box = np.array([[-5.0, -5.0], [5.0, -5.0], [5.0, 5.0], [-5.0, 5.0]])
    inter = box
    for n, o in zip(nxy, off):
        s = 1.0 if n @ fr.com[:2] <= o else -1.0
        inter = P.clip_halfplane(inter, -s * n, -s * o)
    kind = "torsion_upper" if upper else "torsion_lower"
    assert _hausdorff(inter, cones.section(fr, kind)) < 1e-8
    hip = fr.replace(tau_c=cones.TAU_HIP)
    n3, k2 = analytic.torsion_plane_normals(hip, c, upper)
    _, off2 = cones.plane_lines(hip, upper)
    k = fr.b**2 / fr.mass
    shift = (off2 - off) / np.linalg.norm(n3, axis=1)
    assert np.allclose(shift, k * (k2 @ cones.TAU_HIP) / np.linalg.norm(n3, axis=1), atol=1e-12)


def test_fig9_draws_the_sets_of_an_independent_lp():
    """The feasible and CoP sets drawn in fig. 9 against tests/independent_lp.py (1e-6 m)."""
    from ecmp_viz.figures import sets_figs
    from tests.independent_lp import IndependentSetLP, check_polygon

    fig, _ = sets_figs.fig9(ASSETS)
    left, right = fig.axes[:2]
    fr = sets_figs.double_support(ASSETS).frame
    for label, kinds in (("feasible", KINDS), ("cop", ("cop",)), ("friction", ("friction",))):
        check_polygon(IndependentSetLP(fr, kinds), _line_xy(left, label), tol=1e-6)
    # recovering = feasible ∩ {Δξ·(e − e^d − Δξ) > 0} (eq. 50), vertex by vertex
    rec = next(pa.get_xy() for pa in right.patches if pa.get_label() == "recovering")
    assert len(rec) >= 4
    dxi = (fr.dcm - fr.dcm_desired)[:2]
    assert np.all((rec - dxi) @ dxi >= -1e-9)


def test_fig12_qp_points_lie_on_the_exact_boundary():
    from ecmp_viz.figures import sets_figs

    fig, _ = sets_figs.fig12(ASSETS)
    ax = fig.axes[0]
    exact = _line_xy(ax, "exact feasible set")
    pts = _line_xy(ax, "QP (eq. 61), 36 directions a")
    assert len(pts) == 36
    assert max(abs(P.signed_distance(p, exact)) for p in pts) < 1e-5


def test_fig16_law_sweep_follows_eqs_63_and_72():
    """|e_nom − e^d| = (1 + b k_nom)|Δξ| (eq. 63); where hip/height act, V̇_cmd = V̇_hhv =
    −k_hhv |Δξ|² (eqs. 68, 72); e_cmd = e_nom while the ankle set holds e_nom."""
    from ecmp_viz.figures.sets_figs import law_sweep

    s = law_sweep(ASSETS)
    err, b = s["err"], float(s["b"])
    assert np.allclose(s["nom"], (1 + b * float(s["k_nom"])) * err, atol=1e-12)
    hhv = s["v_ankle"] > s["v_hhv"] + 1e-12
    assert hhv.sum() >= 10 and (~hhv).sum() >= 5
    assert np.allclose(s["v_cmd"][hhv], -float(s["k_hhv"]) * err[hhv] ** 2, atol=1e-9)
    inside = np.isclose(s["ankle"], s["nom"], atol=1e-9)
    assert inside.sum() >= 3 and np.allclose(s["cmd"][inside], s["nom"][inside], atol=1e-9)


# -- logs: the post-hoc law, the snapshots ----------------------------------------------------
@pytest.fixture(scope="module")
def balance_push():
    from ecmp_viz.pipeline.figure_logs import read_log_series

    return read_log_series(ASSETS / "demo" / "balance-push.mcap")


#: e_ankle / e_cmd agreement of the re-run with the logged law [m]. The re-run repeats the
#: law's float64 arithmetic on the logged inputs: every logged float round-trips exactly
#: (%.17g), the law's own τ_c / e_z are logged (``controller.law``), and
#: ``law_contact_frames`` gives the contact set the law's ankle QP was built on. Only the
#: contact rotations are not bit-exact (R -> unit quaternion -> R: ≤ ~1e-15 per entry),
#: which moves the CoP corners (≤ 0.13 m from the sole origin) by ≤ ~2e-16 m; 1e-9 m
#: allows a factor 5e6 of amplification by the ankle QP's KKT system. It is a bound on
#: rounding: each thing the re-run could get wrong is orders above it (the commanded
#: instead of the law's τ_c / e_z: centimetres; the logged instead of the law's contacts:
#: ~0.7 mm — ``test_posthoc_law_needs_the_law_inputs_and_contacts``). e_cmd inherits the
#: bound: nominal, e_cmd = e_nom; ankle_saturated, e_cmd = e_ankle; hip_height, e_cmd =
#: e_ankle + Δe_hhv (eq. 72) whose λ Δξ removes the change's component along Δξ.
TOL_E = 1e-9
#: eq. 63 on the same logged ξ, ξ^d, e^d: a few roundings of metre-sized numbers [m].
TOL_NOM = 1e-12


@pytest.fixture(scope="module")
def multi_contact():
    from ecmp_viz.pipeline.figure_logs import read_log_series

    return read_log_series(ASSETS / "demo" / "multi-contact.mcap")


@pytest.mark.parametrize("log", ["balance_push", "multi_contact"])
def test_posthoc_law_matches_the_logged_commands(log, request):
    """The recovery law re-run on every logged frame (the law's own τ_c / e_z from
    ``controller.law``, the contact set it was built on) against the logged e_nom,
    e_ankle, e_cmd, V̇_ankle and phase, within the rounding bounds TOL_E / TOL_NOM;
    V̇_ankle = (Δξ·Δξ − Δξ·Δe_ankle)/b (eq. 67) inherits |Δξ|/b · TOL_E."""
    from ecmp_viz.control.recovery import RecoveryGains
    from ecmp_viz.figures.posthoc import law_contact_frames, rerun_law

    s = request.getfixturevalue(log)
    assert np.isfinite(s.e_z_law).all() and np.isfinite(s.tau_c_law).all()
    nominal_tol = RecoveryGains().nominal_tol_m
    built = law_contact_frames(s)
    checked = {"nominal": 0, "ankle_saturated": 0, "hip_height": 0}
    for i in range(len(s)):
        r = rerun_law(s, i, contacts_from=int(built[i]))
        c = r.command
        assert np.allclose(c.e_nom[:2], s.e_nom_xy[i], rtol=0, atol=TOL_NOM), i
        assert np.abs(c.e_ankle_xy - s.e_ankle_xy[i]).max() <= TOL_E, i
        assert np.abs(c.e_cmd[:2] - s.e_cmd_xy[i]).max() <= TOL_E, i
        dxi = float(np.linalg.norm(s.dcm_error_xy[i]))
        tol_v = dxi / s.b * TOL_E + 1e-15
        assert abs(c.vdot_ankle - s.vdot["ankle"][i]) <= tol_v, i
        assert np.allclose(r.delta_e_ankle_xy, c.e_ankle_xy - s.ecmp_desired[i, :2])
        # the phase (eq. 74) compares |e_ankle − e_nom| with nominal_tol and V̇_ankle with
        # V̇_hhv: the re-run's comparisons move by at most this frame's differences, so the
        # phases agree unless a logged margin is within them
        d_gap = np.linalg.norm(c.e_ankle_xy - s.e_ankle_xy[i]) + np.linalg.norm(
            c.e_nom[:2] - s.e_nom_xy[i]
        )
        d_v = abs(c.vdot_ankle - s.vdot["ankle"][i]) + abs(c.vdot_hhv - s.vdot["hhv"][i])
        gap = float(np.linalg.norm(s.e_ankle_xy[i] - s.e_nom_xy[i]))
        margin_v = abs(s.vdot["ankle"][i] - s.vdot["hhv"][i])
        borderline = abs(gap - nominal_tol) <= d_gap or margin_v <= d_v
        if not borderline:
            assert c.phase == s.phase[i], i
            checked[c.phase] += 1
    assert min(checked.values()) >= 2, checked
    assert sum(checked.values()) >= len(s) - 2, checked


def test_posthoc_law_needs_the_law_inputs_and_contacts(balance_push):
    """What TOL_E guards against, in experiment #1: the commanded (realisable) τ_c / e_z
    differ from the law's on the hip/height frames, and re-running with them, or with the
    logged contacts instead of those the law's ankle QP was built on, misses the logged
    e_ankle by far more than the rounding bound."""
    from dataclasses import replace

    from ecmp_viz.figures.posthoc import law_contact_frames, rerun_law

    s = balance_push
    built = law_contact_frames(s)
    hip = np.array([p == "hip_height" for p in s.phase])
    assert hip.sum() >= 10
    assert np.abs(s.tau_c_law - s.tau_c_cmd)[hip].max() > 1.0  # N·m
    old = replace(s, e_z_law=np.full(len(s), np.nan), tau_c_law=np.full((len(s), 3), np.nan))
    miss_cmd = max(
        np.abs(
            rerun_law(old, i, contacts_from=int(built[i])).command.e_ankle_xy - s.e_ankle_xy[i]
        ).max()
        for i in range(len(s))
    )
    miss_contacts = max(
        np.abs(rerun_law(s, i).command.e_ankle_xy - s.e_ankle_xy[i]).max() for i in range(len(s))
    )
    assert miss_cmd > 1e3 * TOL_E and miss_contacts > 1e3 * TOL_E, (miss_cmd, miss_contacts)


def test_report_like_snapshot_draws_dcm_and_convergence_line(balance_push):
    """Fig. 20's panels: the DCM dot at the logged ξ, the V̇ = 0 line through e^d + Δξ
    with normal Δξ (eq. 57), and the modulated set against the independent LP."""
    from ecmp_viz.figures import experiments
    from tests.independent_lp import IndependentSetLP, check_polygon

    s = balance_push
    fig, _ = experiments.fig20(s)
    from ecmp_viz.figures.snapshots import PAPER_SNAPSHOTS_S, instants_at

    idx = instants_at(s, PAPER_SNAPSHOTS_S[20], steady=1)
    got = np.array([s.t_s[i] for i in idx])
    assert np.all(np.abs(got - np.array(PAPER_SNAPSHOTS_S[20])) <= 0.0101), got
    ax = fig.axes[2]
    i = idx[2]
    dcm = _line_xy(ax, "DCM ξ")[0]
    assert np.allclose(dcm, s.dcm[i, :2])
    line = _line_xy(ax, "V̇ = 0 (eq. 57)")
    dxi = s.dcm_error_xy[i]
    p0 = s.ecmp_desired[i, :2] + dxi
    assert np.allclose((line - p0) @ dxi, 0.0, atol=1e-12)
    r = experiments.frame_sets(s, i)
    assert r.e_real is not None and r.tau_real is not None
    fr = s.inputs[i].frame.replace(e_z=float(r.e_real[2]), tau_c=r.tau_real)
    check_polygon(
        IndependentSetLP(fr, KINDS), _line_xy(ax, "modulated set (realised e_z, τ_c)"), tol=1e-6
    )


def test_step_keys_reach_the_log():
    """The step strategy's Δe_1 (eq. 76), Δe_1 used and Δe_ankle go into the step object."""
    from ecmp_viz.pipeline.sim_log import _step
    from loaders.schema import JSON_SCHEMAS, TOPIC_CONTROLLER, validation_schema

    jsonschema = pytest.importorskip("jsonschema")
    a = {
        "in_contact": np.array([[1, 0]]),
        "step_phase": np.array([1]),
        "touchdown_xy": np.array([[0.5, -0.1]]),
        "swing_t_remaining_s": np.array([0.2]),
        "step_delta_pt_xy": np.array([[-0.1, 0.0]]),
        "step_delta_e1_required_xy": np.array([[-0.2, 0.01]]),
        "step_delta_e1_xy": np.array([[-0.1, 0.01]]),
        "step_delta_e_ankle_xy": np.array([[-0.1, 0.02]]),
    }
    st = _step(a, 0)
    assert st is not None and st["delta_e1_required_xy_m"] == [-0.2, 0.01]
    assert st["delta_e1_xy_m"] == [-0.1, 0.01] and st["delta_e_ankle_xy_m"] == [-0.1, 0.02]
    step_schema = validation_schema(JSON_SCHEMAS[TOPIC_CONTROLLER])["properties"]["step"]
    jsonschema.validate(st, step_schema)
    bad = dict(st, delta_e1_required_xy_m="x")
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, step_schema)


def test_fig3_pyramid_is_inscribed_in_the_coulomb_cone():
    """Fig. 3: the pyramid's section (μ~ = μ/√2, eq. 35) touches the Coulomb cone's circle
    (radius μ h) at its four corners, to 1e-9 m."""
    from ecmp_viz.figures import cones

    fr = cones.single_support(ASSETS)
    c = fr.contacts[0]
    fig, _ = cones.fig3(ASSETS)
    ax = fig.axes[1]
    sq = _line_xy(ax, "friction (τ_c has no effect)")
    circle = _line_xy(ax, "Coulomb cone (μ)")
    r = c.mu * float(fr.com[2] - fr.e_z)
    assert len(sq) == 4
    assert np.allclose(np.linalg.norm(sq - fr.com[:2], axis=1), r, atol=1e-9)
    assert np.allclose(np.linalg.norm(circle - fr.com[:2], axis=1), r, atol=1e-12)
