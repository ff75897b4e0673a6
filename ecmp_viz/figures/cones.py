"""Figs. 2-6 and 10: the single-contact cones and their horizontal sections.

Geometry from :mod:`ecmp_viz.geometry.analytic` (the cones of eqs. 30, 35,
43-44) drawn in 3D, and the exact horizontal sets of
:func:`ecmp_viz.geometry.sets.project_kinds` drawn top-down (eqs. 52-55); the
tests hold the two against each other.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.layout_engine import ConstrainedLayoutEngine

from ecmp_viz.figures import common as cm
from ecmp_viz.geometry import analytic
from ecmp_viz.geometry.contacts import SurfaceContact
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.geometry.sets import project_kinds
from ecmp_viz.scenario import load_scenarios

#: The torque about the CoM of the "hip" illustrations [N·m] (a value, not a result).
TAU_HIP = np.array([20.0, 30.0, 10.0])
#: The lowered vertical eCMP of the height-variation row of fig. 10 [m].
E_Z_LOW = -0.2
DIFFERS = (
    "Differs: our TORO-like model's foot (0.19 m × 0.095 m, μ = 0.4, CoM 0.9 m above "
    "the sole), an example τ_c = (20, 30, 10) N·m chosen here"
)


def single_support(assets: Path) -> Frame:
    """The bundled single-support scenario's frame (one foot, CoM over its centre)."""
    scenarios, _ = load_scenarios(assets / "scenarios" / "single_support.json")
    return scenarios[0].frame


def section(frame: Frame, kind: str) -> np.ndarray:
    """The exact horizontal set of one constraint kind at frame.e_z (eqs. 52-55)."""
    return project_kinds(frame, (kind,)).vertices


def _contact(frame: Frame) -> SurfaceContact:
    c = frame.contacts[0]
    assert isinstance(c, SurfaceContact)
    return c


def _cone3d(ax: Axes, cone: analytic.Cone, color: str, dashed: bool, z: float) -> None:
    v = cone.truncated(z)
    ls = "--" if dashed else "-"
    for p in v[1:]:
        ax.plot(*zip(v[0], p), color=color, ls=ls, lw=0.9)  # type: ignore[misc]
    base = np.vstack([v[1:], v[1:2]])
    ax.plot(base[:, 0], base[:, 1], base[:, 2], color=color, ls=ls, lw=1.2)


def _foot3d(ax: Axes, c: SurfaceContact) -> None:
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    ax.add_collection3d(  # type: ignore[attr-defined]  # a 3D axes (projection="3d")
        Poly3DCollection([c.corners_world], color=cm.CONTACT, alpha=0.7)
    )


def _cone_figure(frame: Frame, kinds: tuple[str, ...], title: str) -> Figure:
    """3D view (left) and top-down sections (right), τ_c ≠ 0 solid, τ_c = 0 dashed."""
    c = _contact(frame)
    hip = frame.replace(tau_c=TAU_HIP)
    fig = cm.new_figure(10.0, 4.2)
    engine = fig.get_layout_engine()
    if isinstance(engine, ConstrainedLayoutEngine):
        engine.set(wspace=0.12)  # room for the 3D axes' z label
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    _foot3d(ax3, c)
    pts = [c.corners_world[:, :2]]
    for kind in kinds:
        col = cm.HEX[kind]
        for fr, dashed in ((frame, True), (hip, False)):
            if kind == "friction" and dashed:
                continue  # τ_c does not move the friction cone (eq. 35)
            _cone3d(ax3, analytic.cone_of(fr, c, kind), col, dashed, frame.e_z)
            s = section(fr, kind)
            pts.append(s)
            lab = f"{kind} (τ_c = 0)" if dashed else f"{kind}, τ_c = (20, 30, 10) N·m"
            if kind == "friction":
                lab = "friction (τ_c has no effect)"
            cm.draw_set(ax2, s, kind, dashed=dashed, label=lab)
    foot = cm.closed(c.corners_world[:, :2])
    ax2.fill(foot[:, 0], foot[:, 1], color=cm.CONTACT, alpha=0.6, label="contact area S")
    cm.draw_point(ax2, frame.com, cm.COM, "CoM x")
    ax3.plot(*frame.com, "o", color=cm.COM)
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax3.set_title("3D view", fontsize=9)
    cm.frame_view(ax2, pts)
    ax2.set_title(f"top-down at e_z = {frame.e_z:.2f} m", fontsize=9)
    cm.legend(ax2, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    fig.suptitle(title, fontsize=10)
    return fig


def fig2(assets: Path) -> tuple[Figure, str]:
    """Fig. 2: the CoP cone (eq. 30), shifted by τ_c."""
    fr = single_support(assets)
    fig = _cone_figure(fr, ("cop",), "CoP constraint (eq. 30)")
    return fig, f"Reproduces fig. 2: the CoP cone and its section. {DIFFERS}."


def fig3(assets: Path) -> tuple[Figure, str]:
    """Fig. 3: the friction pyramid cone (eq. 35) and the true Coulomb cone."""
    fr = single_support(assets)
    c = _contact(fr)
    fig = _cone_figure(fr, ("friction",), "translational friction (eq. 35)")
    ax2 = fig.axes[1]
    h = float(fr.com[2] - fr.e_z)
    th = np.linspace(0, 2 * np.pi, 121)
    circle = fr.com[:2] + c.mu * h * np.column_stack([np.cos(th), np.sin(th)])
    ax2.plot(
        circle[:, 0],
        circle[:, 1],
        color=cm.HEX["friction"],
        lw=0.8,
        ls=":",
        label="Coulomb cone (μ)",
    )
    cm.frame_view(ax2, [circle, c.corners_world[:, :2]])
    cm.legend(ax2, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    return fig, (
        "Reproduces fig. 3: the friction cone, its inner pyramid (μ~ = μ/√2) and the "
        f"Coulomb cone's section (dotted). {DIFFERS}."
    )


def fig6(assets: Path) -> tuple[Figure, str]:
    """Fig. 6: the rotational-friction cones (eqs. 43-44), shifted by τ_c."""
    fr = single_support(assets)
    fig = _cone_figure(fr, ("torsion_upper", "torsion_lower"), "rotational friction (eqs. 43-44)")
    return fig, f"Reproduces fig. 6: the upper and lower rotational-friction cones. {DIFFERS}."


def plane_lines(frame: Frame, upper: bool) -> tuple[np.ndarray, np.ndarray]:
    """The four planes of eq. (36) (upper) / (37) (lower) cut at z = e_z.

    Returns (normals_xy (4, 2), offsets (4,)): line j is {e : n_j,xy · e = offset_j}.
    """
    c = _contact(frame)
    N, K2 = analytic.torsion_plane_normals(frame, c, upper)
    k = frame.b**2 / frame.mass
    rhs = N @ frame.com + k * (K2 @ frame.tau_c)
    return N[:, :2], rhs - N[:, 2] * frame.e_z


def friction_vertices(frame: Frame) -> np.ndarray:
    """(4, 2) vertices c^ver of the friction pyramid's section at e_z (eq. 35)."""
    return analytic.friction_cone(frame, _contact(frame)).section(frame.e_z)


def _construction(ax: Axes, frame: Frame, upper: bool, base: Frame | None) -> list[np.ndarray]:
    c = _contact(frame)
    kind = "torsion_upper" if upper else "torsion_lower"
    col = cm.HEX[kind]
    corners = c.corners_world[:, :2]
    fv = friction_vertices(frame)
    ax.plot(corners[:, 0], corners[:, 1], "o", color="#000000", ms=4, label="p^ver (contact)")
    ax.plot(fv[:, 0], fv[:, 1], "o", color=cm.HEX["friction"], ms=4, label="c^ver (friction)")
    cm.draw_point(ax, frame.com, cm.COM, "CoM x")
    nxy, off = plane_lines(frame, upper)
    view = np.vstack([corners, fv, frame.com[None, :2]])
    half = float(np.abs(view - frame.com[:2]).max()) * 1.5
    for j in range(4):
        n = nxy[j]
        p0 = n * off[j] / float(n @ n)
        cm.draw_line(
            ax,
            p0,
            n / np.linalg.norm(n),
            "planes of eq. 36/37" if j == 0 else None,
            color=col,
            half=3 * half,
        )
    cone = analytic.torsion_cone(frame, c, upper)
    for r in cone.rays:  # the planes' pairwise intersections, projected top-down
        t = (frame.e_z - cone.apex[2]) / r[2]
        q = cone.apex + t * r
        ax.plot([cone.apex[0], q[0]], [cone.apex[1], q[1]], ls=":", color=col, lw=1.0)
    s = section(frame, kind)
    cm.draw_set(ax, s, kind, fill=True, label="feasible set (this limit)")
    if base is not None:
        bn, boff = plane_lines(base, upper)
        k = frame.b**2 / frame.mass
        _, K2 = analytic.torsion_plane_normals(frame, c, upper)
        for j in range(4):  # each plane moves along its normal (grey arrows)
            n = bn[j] / np.linalg.norm(bn[j])
            p = bn[j] * boff[j] / float(bn[j] @ bn[j])
            d = (off[j] - boff[j]) / float(np.linalg.norm(bn[j]))
            ax.annotate(
                "",
                xy=tuple(p + d * n),
                xytext=tuple(p),
                arrowprops={"arrowstyle": "->", "color": cm.GREY},
            )
        apex0 = analytic.torsion_cone(base, c, upper).apex
        ax.annotate(
            "",
            xy=tuple(cone.apex[:2]),
            xytext=tuple(apex0[:2]),
            arrowprops={"arrowstyle": "->", "color": col, "lw": 1.5},
        )
        ax.plot([], [], color=col, lw=1.5, label="apex shift (b²/m) N⁻¹K₂τ_c")
        del k
    ax.set_xlim(frame.com[0] - half, frame.com[0] + half)
    ax.set_ylim(frame.com[1] - half, frame.com[1] + half)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, lw=0.3, alpha=0.5)
    return [s]


def _construction_figure(assets: Path, upper: bool) -> Figure:
    fr = single_support(assets)
    # the CoM off the foot centre, as in the paper's drawing, so the planes are distinct
    fr = fr.replace(com=fr.com + np.array([0.03, 0.02, 0.0]))
    fig = cm.new_figure(10.0, 4.6)
    a1 = fig.add_subplot(1, 2, 1)
    a2 = fig.add_subplot(1, 2, 2)
    _construction(a1, fr, upper, None)
    a1.set_title("τ_c = 0", fontsize=9)
    _construction(a2, fr.replace(tau_c=TAU_HIP), upper, fr)
    a2.set_title("τ_c = (20, 30, 10) N·m", fontsize=9)
    cm.legend(a2, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    return fig


def fig4(assets: Path) -> tuple[Figure, str]:
    """Fig. 4: construction of the upper rotational-friction set (eq. 36)."""
    return _construction_figure(assets, True), (
        "Reproduces fig. 4 (upper limit): the four planes of eq. 36 cut at e_z = 0 (orange "
        "lines), each through one contact vertex and one friction-pyramid vertex; their "
        "pairwise intersections (dotted), the set (orange) and, right, the planes' shifts "
        "(grey arrows) and the apex shift (orange arrow) under τ_c. The paper's two upper "
        f"panels are merged into one. {DIFFERS}; CoM moved 3 cm / 2 cm off the foot centre."
    )


def fig5(assets: Path) -> tuple[Figure, str]:
    """Fig. 5: construction of the lower rotational-friction set (eq. 37)."""
    return _construction_figure(assets, False), (
        "Reproduces fig. 5 (lower limit, magenta), as fig. 4 with the planes of eq. 37, "
        f"plus the τ_c ≠ 0 panel that the paper shows only for the upper limit. {DIFFERS}."
    )


def fig10(assets: Path) -> tuple[Figure, str]:
    """Fig. 10: each constraint's set under the ankle, hip and height strategies."""
    fr = single_support(assets)
    rows = (
        ("ankle: e_z = 0, τ_c = 0", fr),
        ("hip: τ_c = (20, 30, 10) N·m", fr.replace(tau_c=TAU_HIP)),
        (f"height: e_z = {E_Z_LOW} m", fr.replace(e_z=E_Z_LOW)),
    )
    kinds = ("cop", "friction", "torsion_upper", "torsion_lower")
    fig = cm.new_figure(11.0, 8.2)
    base = {k: section(fr, k) for k in kinds}
    c = _contact(fr)
    foot = cm.closed(c.corners_world[:, :2])
    for i, (title, f) in enumerate(rows):
        for j, k in enumerate(kinds):
            ax = fig.add_subplot(3, 4, 4 * i + j + 1)
            s = section(f, k)
            ax.fill(foot[:, 0], foot[:, 1], color=cm.CONTACT, alpha=0.5)
            if i:
                cm.draw_set(ax, base[k], "ankle", dashed=True, lw=1.0, label="ankle set (row 1)")
            cm.draw_set(ax, s, k, label=k)
            cm.frame_view(ax, [s, base[k], foot], min_half=0.12)
            ax.tick_params(labelsize=7)
            if j == 0:
                ax.set_ylabel(f"{title}\ny [m]", fontsize=8)
            if i == 0:
                ax.set_title(k, fontsize=9)
    fig.axes[4].legend(fontsize=7, loc="lower left")
    return fig, (
        "Reproduces fig. 10 (top-down views only; no side views): rows ankle, hip (τ_c) "
        f"and height variation (e_z = {E_Z_LOW} m), columns CoP, translational friction, "
        f"rotational friction upper/lower; dashed grey = the ankle row's set. {DIFFERS}."
    )
