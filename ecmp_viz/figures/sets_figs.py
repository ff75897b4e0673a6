"""Figs. 8, 9, 12 and 16: the convergence set, feasible/recovering sets, the QP, the law.

From the bundled double-support scenario (DCM pushed 5 cm forward), with
:func:`ecmp_viz.geometry.sets.compute_sets` (exact), the paper's QP
(:func:`ecmp_viz.geometry.qp.boundary_points`, eq. 61) and the recovery law
(:class:`ecmp_viz.control.recovery.RecoveryLaw`, eqs. 63-74).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ecmp_viz.control.recovery import RecoveryGains, RecoveryLaw
from ecmp_viz.figures import common as cm
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.geometry.qp import boundary_points
from ecmp_viz.geometry.sets import compute_sets
from ecmp_viz.scenario import Scenario, load_scenarios

DIFFERS = "Differs: our TORO-like model's feet (0.19 m × 0.095 m, μ = 0.4) in flat double support"


def double_support(assets: Path) -> Scenario:
    """The bundled double-support scenario (DCM 5 cm ahead of its reference)."""
    scenarios, _ = load_scenarios(assets / "scenarios" / "double_support.json")
    return scenarios[0]


def _feet(ax, frame: Frame) -> list[np.ndarray]:  # noqa: ANN001
    out = []
    for c in frame.contacts:
        corners = getattr(c, "corners_world", None)
        if corners is None:
            continue
        p = cm.closed(corners[:, :2])
        ax.fill(p[:, 0], p[:, 1], color=cm.CONTACT, alpha=0.5, lw=0)
        out.append(p)
    return out


def fig8(assets: Path) -> tuple[Figure, str]:
    """Fig. 8: eCMPs of instantaneous DCM-error convergence (eqs. 50, 57), law (22)'s ray."""
    fr = double_support(assets).frame
    assert fr.dcm is not None and fr.dcm_desired is not None
    e_d = fr.ecmp_desired_or_default
    assert e_d is not None
    dxi = fr.dcm - fr.dcm_desired
    hp = compute_sets(fr).dcm_halfplane
    assert hp is not None
    fig = cm.new_figure(10.0, 4.2)
    side, top = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    # side view (x-z): the V̇ = 0 plane through e^d + Δξ with normal Δξ is vertical here
    for ax, (i, j) in ((side, (0, 2)), (top, (0, 1))):
        ks = np.linspace(-2.0, 8.0, 41)  # law (22): e = e^d + (1 + b k) Δξ for K_ξ = k I
        ray = e_d[None, :] + (1 + fr.b * ks)[:, None] * dxi[None, :]
        ax.plot(ray[:, i], ray[:, j], ":", color=cm.ECMP, lw=1.5, label="law (22), varying K_ξ")
        for p, col, lab, des in (
            (fr.dcm_desired, cm.DCM, "desired DCM ξ^d", True),
            (e_d, cm.ECMP, "desired eCMP e^d", True),
            (fr.dcm, cm.DCM, "DCM ξ", False),
            (fr.com, cm.COM, "CoM x", False),
        ):
            cm.draw_point(ax, p[[i, j]], col, lab if ax is top else None, desired=des)
            if des:
                cm.draw_point(ax, p[[i, j]], col, None)
    b = e_d + dxi
    side.axvline(b[0], color=cm.GREEN, lw=1.6, label="V̇ = 0 (eq. 57)")
    side.axvspan(b[0], b[0] + 0.4, color=cm.GREEN, alpha=0.15, label="V̇ < 0 (eq. 50)")
    side.set_xlim(-0.2, 0.5)
    side.set_ylim(-0.3, 1.1)
    side.set_xlabel("x [m]")
    side.set_ylabel("z [m]")
    side.set_title("side view", fontsize=9)
    side.grid(True, lw=0.3, alpha=0.5)
    cm.draw_line(top, hp.point, hp.normal, "V̇ = 0 (eq. 57)")
    top.axvspan(b[0], b[0] + 0.4, color=cm.GREEN, alpha=0.15)
    _feet(top, fr)
    top.set_xlim(-0.2, 0.5)
    top.set_ylim(-0.35, 0.35)
    top.set_aspect("equal")
    top.set_xlabel("x [m]")
    top.set_ylabel("y [m]")
    top.set_title("top-down (e_z = 0)", fontsize=9)
    top.grid(True, lw=0.3, alpha=0.5)
    cm.legend(side, loc="lower left")
    cm.legend(top, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    return fig, (
        "Reproduces fig. 8: the eCMPs that make the DCM error converge instantaneously "
        "(green half-space, boundary V̇ = 0 of eqs. 50/57) and the ray of law (22) for "
        f"varying K_ξ (purple dotted); side and top-down instead of 3D. {DIFFERS}, Δξ = 5 cm in x."
    )


def fig9(assets: Path) -> tuple[Figure, str]:
    """Fig. 9: per-constraint sets, the feasible set, the convergence line, recovering set."""
    sc = double_support(assets)
    fr = sc.frame
    sets = compute_sets(fr, sc.constraints)
    P = sets.polygons
    fig = cm.new_figure(10.0, 4.4)
    left, right = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    feet = _feet(left, fr) + _feet(right, fr)
    for k in ("cop", "friction", "torsion_upper", "torsion_lower"):
        cm.draw_set(left, P[k], k, label=k)
    cm.draw_set(left, P["feasible"], "feasible", lw=2.2, label="feasible")
    cm.draw_set(right, P["feasible"], "feasible", lw=2.2, label="feasible")
    hp = sets.dcm_halfplane
    if hp is not None:
        cm.draw_line(right, hp.point, hp.normal, "V̇ = 0 (eq. 57)", half=0.5)
    cm.draw_set(right, P["recovering"], "recovering", fill=True, label="recovering")
    cm.draw_point(right, fr.dcm, cm.DCM, "DCM ξ")
    view = [P["feasible"], *feet]
    cm.frame_view(left, view + [P["cop"]], min_half=0.2)
    cm.frame_view(right, view, min_half=0.2)
    cm.legend(left, loc="upper left", bbox_to_anchor=(0.0, -0.15), ncol=3)
    cm.legend(right, loc="upper left", bbox_to_anchor=(0.0, -0.15), ncol=2)
    return fig, (
        "Reproduces fig. 9: left, the sets of the CoP (blue), translational friction (red), "
        "rotational friction upper (orange) / lower (magenta) constraints and their "
        "intersection (black); right, the convergence boundary (green) and the recovering "
        f"set (purple). {DIFFERS} (the paper draws one foot)."
    )


def fig12(assets: Path) -> tuple[Figure, str]:
    """Fig. 12: the paper's QP (eq. 61) sampling the boundary, τ_c ≠ 0, e_z below ground."""
    sc = double_support(assets)
    fr = sc.frame.replace(e_z=-0.2, tau_c=np.array([10.0, 25.0, 5.0]))
    exact = compute_sets(fr, sc.constraints).polygons["feasible"]
    pts = boundary_points(fr, sc.constraints, directions=36)
    fig = cm.new_figure(6.0, 5.0)
    ax = fig.add_subplot(1, 1, 1)
    feet = _feet(ax, fr)
    cm.draw_set(ax, exact, "feasible", lw=2.0, label="exact feasible set")
    if pts is not None:
        ax.plot(
            pts[:, 0],
            pts[:, 1],
            "o",
            mfc="none",
            color="#555555",
            ms=6,
            label="QP (eq. 61), 36 directions a",
        )
        e_d = fr.ecmp_desired_or_default
        assert e_d is not None
        for p in pts:
            ax.plot([e_d[0], p[0]], [e_d[1], p[1]], color="#cccccc", lw=0.5)
    cm.frame_view(ax, [exact, *feet])
    cm.legend(ax, loc="upper left", bbox_to_anchor=(0.0, -0.12))
    return fig, (
        "Reproduces fig. 12: the feasible set in double support with τ_c = (10, 25, 5) N·m "
        "and e_z = −0.2 m (below the ground), exact (black) and the paper's QP (eq. 61) "
        f"rotating a around z (circles). {DIFFERS}."
    )


def law_sweep(assets: Path, n: int = 60) -> dict[str, np.ndarray]:
    """The recovery law (eqs. 63-74) on the double-support frame for |Δξ| = 0 … 0.2 m in +x."""
    sc = double_support(assets)
    fr = sc.frame
    gains = RecoveryGains(k_nom_per_s=sc.k_nom or 4.0, k_hhv_per_s=sc.k_hhv or 1.0)
    law = RecoveryLaw.for_contacts(fr.contacts, gains, sc.constraints)
    e_d = fr.ecmp_desired_or_default
    assert e_d is not None and fr.dcm_desired is not None
    err = np.linspace(0.0, 0.2, n)
    out: dict[str, list[float]] = {
        k: [] for k in ("nom", "ankle", "cmd", "v_nom", "v_ankle", "v_hhv", "v_cmd")
    }
    for d in err:
        xi = fr.dcm_desired + np.array([d, 0.0, 0.0])
        c = law.step(fr.com, fr.b, fr.mass, xi, fr.dcm_desired, e_d, fr.tau_c, e_z_cmd_m=0.0)
        out["nom"].append(float(np.linalg.norm(c.e_nom[:2] - e_d[:2])))
        out["ankle"].append(float(np.linalg.norm(c.e_ankle_xy - e_d[:2])))
        out["cmd"].append(float(np.linalg.norm(c.e_cmd[:2] - e_d[:2])))
        for k in ("nom", "ankle", "hhv", "cmd"):
            out[f"v_{k}"].append(float(getattr(c, f"vdot_{k}")))
    res = {k: np.asarray(v) for k, v in out.items()}
    res["err"] = err
    res["b"] = np.array(fr.b)
    res["k_nom"], res["k_hhv"] = np.array(gains.k_nom_per_s), np.array(gains.k_hhv_per_s)
    return res


def fig16(assets: Path) -> tuple[Figure, str]:
    """Fig. 16: |Δe| over |Δξ| of the law (74) and the four V̇ (eqs. 67-68)."""
    s = law_sweep(assets)
    err, b = s["err"], float(s["b"])
    fig = cm.new_figure(7.0, 6.5)
    top, bot = fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2)
    hi = err[-1] * (1 + b * float(s["k_nom"])) * 1.1
    top.fill_between(err, err, hi, color=cm.GREEN, alpha=0.12, label="K_ξ > 0: converges")
    top.fill_between(err, 0, err, color=cm.HEX["friction"], alpha=0.10, label="K_ξ < 0: diverges")
    for k, lab in (("k_nom", "k_nom"), ("k_hhv", "k_hhv")):
        top.plot(
            err,
            err * (1 + b * float(s[k])),
            color="#777777",
            lw=0.8,
            ls="-.",
            label=f"origin line 1 + b·{lab}",
        )
    top.plot(err, s["nom"], color=cm.SERIES["nom"], label="|e_nom − e^d| (eq. 63)")
    top.plot(err, s["ankle"], color=cm.SERIES["ankle"], label="|e_ankle − e^d| (eq. 64)")
    top.plot(err, s["cmd"], "--", color=cm.ECMP, lw=1.8, label="|e_cmd − e^d| (eq. 74)")
    top.set_xlim(0, err[-1])
    top.set_ylim(0, hi)
    top.set_xlabel("|Δξ| [m]")
    top.set_ylabel("|Δe| [m]")
    top.grid(True, lw=0.3, alpha=0.5)
    cm.legend(top, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    for k in ("nom", "ankle", "hhv", "cmd"):
        bot.plot(
            err,
            s[f"v_{k}"],
            ls="--" if k == "cmd" else "-",
            color=cm.SERIES.get(k, cm.ECMP),
            label=f"V̇_{k}",
        )
    bot.set_xlim(0, err[-1])
    bot.set_xlabel("|Δξ| [m]")
    bot.set_ylabel("V̇ [m²/s]")
    bot.grid(True, lw=0.3, alpha=0.5)
    cm.legend(bot, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    return fig, (
        "Reproduces fig. 16 (top) from the recovery law run on the double-support frame for "
        "a DCM error growing in +x (k_nom = 4, k_hhv = 1 1/s); the bottom panel shows the "
        f"four V̇ instead of the paper's lower plot. {DIFFERS}."
    )
