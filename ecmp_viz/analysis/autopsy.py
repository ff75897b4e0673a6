"""The fall autopsy of a log (DESIGN.md contract 3): when it fell, why, what would have saved it.

Controller-agnostic: it reads only what every log carries (CoM, base pose,
contacts with their wrenches or poses, the DCM) and the per-frame capture
margins (:mod:`ecmp_viz.analysis.capture`).

**Fall rule.** A *pose condition* holds at a sample where either (a) the CoM
height is below FALL_COM_FRAC (0.7) of its initial height (median of the first
0.1 s; ``com_height``), or (b) the base (trunk) is tilted more than FALL_TILT_DEG
(45°) from its initial orientation while the CoM is below FALL_TILT_COM_FRAC
(0.85) of its initial height (``trunk_tilt``). The tilt alone is no fall: the hip
strategy pitches a supported robot's pelvis far (TORO's reaches 74° on the roller
board of exp. #2, and 43° in exp. #1, with the CoM above 0.92 of its height), and
a rigid body tipping over its sole edge passes (b) near 45°.

The pose condition alone is not a fall either: a robot that squats deep or bows
(pelvis > 45°, CoM < 0.85) on its feet and stands back up passes it (MuJoCo,
tests/test_autopsy_talos.py: Talos squatting to 0.62 of its CoM height, and
bowing with the pelvis at 67° and the CoM at 0.80, only the soles touching the
floor; Simulation #1 at 0°, ankle+hhv, 30.9 N·s: the pelvis at 101°). A *run* of
the pose condition (samples merged over gaps <= GAP_S) is a fall when

1. it lasts to the end of the log (``fall_basis: "log_end"``): the log does
   not show the robot coming back. RL rollouts and stopped simulations end at
   the fall, often at its first sample (the termination test is a pose test);
   a log that ends during a deep posture is therefore called a fall (the log
   cannot tell it from the start of one); or
2. the log's contacts stop carrying the robot (``"unsupported"``): by Newton,
   the vertical force of everything the robot touches is m (g + z̈) (z̈ of the
   CoM); where every contact of the log has a measured wrench, the sum of their
   f_z, averaged over SUPPORT_WINDOW_S (0.05 s, the impulse balance: force
   noise and impact spikes average out, z̈ comes from the change of ż over the
   window), below SUPPORT_FRAC (0.5) of m (g + z̈) means another body carries
   more than the feet: the robot lies or sits on it. Counted only where
   m (g + z̈) >= SUPPORT_MIN_FRAC (0.5) m g: near free fall nothing carries
   anything (the feet unload before the impact, which then shows). It must last
   PERSIST_S (0.03 s, the saturation events' persistence) within the run.
   Measured (MuJoCo, Talos, tests/test_autopsy_talos.py): lying after a fall the
   feet carry 0.25-0.30 m g on average (0 face down; the heels under the legs on
   its back); squatting or bowing the window mean of Σ f_z is m (g + z̈) within
   0.2 % (z̈ of MuJoCo's CoM; Σ f_z itself 0.78-1.36 m g), so 0.5 sits between
   with margin both ways. A robot that fell, lay on the ground and got up again
   is a fall by this clause; without wrenches (kinematic contacts: a sole lying
   on its edge still touches the ground, so the sole poses cannot tell) only
   clause 1 applies.

A run that ends before the log does, with the contacts carrying the weight
throughout, is a deep supported posture the robot came back from: no fall. The
fall time is the first sample of the first run that is a fall, so it is the
old rule's time whenever the robot went down at once (the Talos falls of
tests/test_autopsy_talos.py land in the physics' [fall under way, impact]); a
robot that squats and then sits down on the floor in one run is dated from the
squat's start. The live session (:mod:`ecmp_viz.sim.live`) applies clause 2 only:
its run goes on.
In a simulation (:func:`ecmp_viz.sim.metrics.fall`) the first contact of a body
other than the end effectors with the world is a fall as well.

**Safe state.** A sample is safe when no active contact is saturated (tilting,
sliding or twisting, :mod:`ecmp_viz.analysis.contact_state`) and the DCM is
inside the ankle feasible set (capture margin >= 0, sec. 5.1.1).

**Cause.** The first persistent saturation (>= PERSIST_S, runs merged over
gaps <= GAP_S, :mod:`ecmp_viz.analysis.events`) that is still under way after
the last safe sample before the fall: the root of the chain. A foot that
slides and then tips has its sliding event first, so friction is the cause;
events that start on the same sample are ranked friction, cop, torsion. When
no saturation is seen (e.g. no wrench and no motion of the soles before the
fall), the cause is the limiting constraint (:mod:`ecmp_viz.analysis.limiting`)
of the ankle set at the DCM at the capture loss (``basis: "capture_loss"``).

**Capture loss.** The start of the last run of negative ankle capture margin
that lasts until the fall (no fall: the first persistent negative run).

**Rescue**, computed on the frame of the most negative capture margin within
RESCUE_HORIZON_S (0.2 s) after the capture loss, and before the fall (the
state frozen there; later frames are the fall itself): the step that would
have caught the DCM (``step_distance_m`` = the distance from ξ to the ankle
set), and for the cause the contact parameter that keeps ξ in the ankle set:
friction/torsion → ``mu_required`` (one μ for every contact, bisection to
1e-4; for these causes the largest μ that any frame of the window needs, among
the frames some μ ≤ MU_MAX can help, at ``mu_required_t_s``), cop →
``foot_length_required_m`` / ``foot_width_required_m`` of the cause contact
(sole and CoP box scaled about the sole centre, bisection to 0.1 mm), null
when not reached within ``MU_MAX`` or ``SIZE_MAX_SCALE``; the
rescue is empty when ξ never left the ankle set before the fall.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ecmp_viz.analysis.capture import ankle_height, capture_margin
from ecmp_viz.analysis.contact_state import ContactState
from ecmp_viz.analysis.events import GAP_S, PERSIST_S, Event, contact_events, runs
from ecmp_viz.analysis.limiting import limiting_constraint
from ecmp_viz.geometry.contacts import PointContact, SurfaceContact
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.spatial import GRAVITY_MPS2

FALL_COM_FRAC = 0.7
FALL_TILT_DEG = 45.0
FALL_TILT_COM_FRAC = 0.85
#: Initial posture: medians over the first this many seconds.
INITIAL_S = 0.1
MU_MAX = 3.0
SIZE_MAX_SCALE = 4.0
#: Ranking of saturations that start on the same sample (contract 3: slide, then tip).
#: CoP before torsion: the torsion rows of eqs. 6-9 contain the CoP diamond
#: |p_x| + |p_y| <= p_x^max + p_y^max, so a CoP reaching a corner trips both at once.
_TIE = {"friction": 0, "cop": 1, "torsion_upper": 2, "torsion_lower": 2}
#: The rescue is computed on the worst frame this long after the capture loss [s].
RESCUE_HORIZON_S = 0.2
#: Clause 2 of the fall rule (module docstring): the contacts carry less than this
#: fraction of m (g + z̈) ...
SUPPORT_FRAC = 0.5
#: ... where m (g + z̈) is at least this fraction of m g ...
SUPPORT_MIN_FRAC = 0.5
#: ... both averaged over this centred window [s].
SUPPORT_WINDOW_S = 0.05

#: ``frame_at(t_s) -> (frame, ξ_xy)``: the geometric frame and the DCM at a time.
FrameAt = Callable[[float], "tuple[Frame, np.ndarray] | None"]


def base_tilt_deg(q_wxyz: np.ndarray, q0_wxyz: np.ndarray) -> np.ndarray:
    """Angle between each base z axis and the initial one [deg]."""

    def z_axis(q: np.ndarray) -> np.ndarray:
        w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
        return np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], -1)

    q = np.asarray(q_wxyz, float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    q0 = np.asarray(q0_wxyz, float)
    z0 = z_axis(q0 / np.linalg.norm(q0))
    c = np.clip(z_axis(q) @ z0, -1.0, 1.0)
    return np.degrees(np.arccos(c))


def fall_rule_mask(
    com_z: np.ndarray, com_z0: float, tilt_deg: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The pose condition of the module's fall rule per sample: (CoM low, trunk tipped over).

    The one pose test of "fell" (the autopsy, the simulation's outcome and the live
    session use it): the CoM below ``FALL_COM_FRAC`` of its initial height, or the base
    tilted more than ``FALL_TILT_DEG`` from its initial orientation with the CoM below
    ``FALL_TILT_COM_FRAC`` of its initial height. A run of it is a fall only when it
    lasts to the end of the log or the contacts stop carrying the robot
    (:func:`fall_verdict`).
    """
    z = np.asarray(com_z, float)
    low = z < FALL_COM_FRAC * com_z0
    if tilt_deg is None:
        return low, np.zeros_like(low)
    over = (np.asarray(tilt_deg, float) > FALL_TILT_DEG) & (z < FALL_TILT_COM_FRAC * com_z0)
    return low, over


def unsupported_mask(
    t_s: np.ndarray,
    com_z: np.ndarray,
    support_fz_N: np.ndarray,
    mass_kg: float,
    com_vz: np.ndarray | None = None,
    window_s: float = SUPPORT_WINDOW_S,
) -> np.ndarray:
    """Per sample: the log's contacts carry < SUPPORT_FRAC of m (g + z̈) (module docstring).

    Impulse balance over a centred window W: mean Σ f_z against
    m (g + (ż(t + W/2) − ż(t − W/2)) / W); False where Σ f_z is not measured (NaN) or
    m (g + z̈) < SUPPORT_MIN_FRAC m g.

    Args:
        t_s, com_z: (N,) [s], [m]; support_fz_N: (N,) Σ f_z of the log's contacts [N]
            (world z; NaN where a wrench is missing); mass_kg: the robot's mass;
            com_vz: (N,) CoM vertical velocity [m/s] (default: the gradient of com_z).
    """
    t = np.asarray(t_s, float)
    n = len(t)
    fz = np.asarray(support_fz_N, float)
    if n < 2 or not (mass_kg > 0.0) or fz.shape != t.shape:
        return np.zeros(n, bool)
    vz = None if com_vz is None else np.asarray(com_vz, float)
    if vz is None or vz.shape != t.shape or not np.isfinite(vz).all():
        vz = np.gradient(np.asarray(com_z, float), t)
    lo = np.clip(np.searchsorted(t, t - 0.5 * window_s, side="left"), 0, n - 1)
    hi = np.clip(np.searchsorted(t, t + 0.5 * window_s, side="right") - 1, 0, n - 1)
    span = t[hi] - t[lo]
    ok = span > 0
    zdd = np.where(ok, (vz[hi] - vz[lo]) / np.where(ok, span, 1.0), 0.0)
    measured = np.isfinite(fz)
    csum = np.concatenate([[0.0], np.cumsum(np.where(measured, fz, 0.0))])
    cnt = np.concatenate([[0], np.cumsum(measured)])
    k = cnt[hi + 1] - cnt[lo]
    all_measured = k == hi - lo + 1
    mean_fz = (csum[hi + 1] - csum[lo]) / np.maximum(k, 1)
    need = mass_kg * (GRAVITY_MPS2 + zdd)
    return (
        ok
        & all_measured
        & (need >= SUPPORT_MIN_FRAC * mass_kg * GRAVITY_MPS2)
        & (mean_fz < SUPPORT_FRAC * need)
    )


@dataclass(frozen=True)
class FallVerdict:
    """What :func:`fall_verdict` found: the fall time [s], the pose criterion that
    fired first in the fall's run (``com_height`` / ``trunk_tilt``) and why that run is
    a fall (``log_end`` / ``unsupported``); all None when the robot did not fall.
    ``excused_s``: the starts of pose-condition runs it came back from [s]."""

    t_s: float | None = None
    rule: str | None = None
    basis: str | None = None
    excused_s: tuple[float, ...] = ()


def fall_verdict(
    t_s: np.ndarray,
    com_z: np.ndarray,
    base_quat_wxyz: np.ndarray | None = None,
    *,
    support_fz_N: np.ndarray | None = None,
    mass_kg: float | None = None,
    com_vz: np.ndarray | None = None,
    log_end_is_fall: bool = True,
) -> FallVerdict:
    """The module's fall rule (module docstring) on one log.

    Args:
        t_s, com_z: (N,) [s], [m]; base_quat_wxyz: (N, 4) or None (no tilt test).
        support_fz_N: (N,) Σ f_z of the log's contacts [N] (NaN where not measured),
            with ``mass_kg``; None: clause 2 is not tested. com_vz: (N,) [m/s] or None.
        log_end_is_fall: clause 1 (False: a log that goes on, e.g. a live session).
    """
    t = np.asarray(t_s, float)
    z = np.asarray(com_z, float)
    if not len(t):
        return FallVerdict()
    first = t <= t[0] + INITIAL_S
    z0 = float(np.nanmedian(z[first]))
    tilt = None
    if base_quat_wxyz is not None and len(base_quat_wxyz) == len(t):
        q = np.asarray(base_quat_wxyz, float)
        tilt = base_tilt_deg(q, np.median(q[first], axis=0))
    low, over = fall_rule_mask(z, z0, tilt)
    unsup = np.zeros(len(t), bool)
    if support_fz_N is not None and mass_kg is not None:
        unsup = unsupported_mask(t, z, support_fz_N, mass_kg, com_vz)
    excused: list[float] = []
    finite = np.flatnonzero(np.isfinite(z))
    last = int(finite[-1]) if len(finite) else len(t) - 1  # trailing NaN frames: no news
    for i0, i1 in runs(t, low | over, min_s=0.0, gap_s=GAP_S):
        sel = slice(i0, i1 + 1)
        unloaded = runs(t[sel], unsup[sel], min_s=PERSIST_S, gap_s=0.0)
        to_end = log_end_is_fall and i1 >= last
        basis = "unsupported" if unloaded else "log_end" if to_end else None
        if basis is None:
            excused.append(float(t[i0]))
            continue
        # the criterion that fired first in this run (ties: the CoM height)
        j_low = np.flatnonzero(low[sel])
        j_over = np.flatnonzero(over[sel])
        j = min(
            (int(x[0]), why) for x, why in ((j_low, "com_height"), (j_over, "trunk_tilt")) if len(x)
        )
        return FallVerdict(float(t[i0 + j[0]]), j[1], basis, tuple(excused))
    return FallVerdict(excused_s=tuple(excused))


def fall_time(
    t_s: np.ndarray,
    com_z: np.ndarray,
    base_quat_wxyz: np.ndarray | None = None,
    **support: Any,
) -> tuple[float | None, str | None]:
    """(fall time [s], the pose criterion) by the module's fall rule, or (None, None).

    ``support``: the keyword arguments of :func:`fall_verdict`.
    """
    v = fall_verdict(t_s, com_z, base_quat_wxyz, **support)
    return v.t_s, v.rule


@dataclass(frozen=True)
class Autopsy:
    """The "autopsy" of summary.json (DESIGN.md contract 3), plus the events it used."""

    fell: bool
    fall_time_s: float | None
    fall_rule: str | None
    cause: dict[str, object]
    first_saturation: dict[str, object] | None
    capture_lost_s: float | None
    capture_margin_min_m: float | None
    rescue: dict[str, object]
    events: tuple[Event, ...] = ()
    extra: dict[str, object] = field(default_factory=dict)

    def to_json(self) -> dict[str, object]:
        out: dict[str, object] = {
            "fell": self.fell,
            "fall_time_s": self.fall_time_s,
            "cause": self.cause,
            "first_saturation": self.first_saturation,
            "capture_lost_s": self.capture_lost_s,
            "capture_margin_min_m": self.capture_margin_min_m,
            "rescue": self.rescue,
            "fall_rule": self.fall_rule,
            "persistence_s": PERSIST_S,
            "gap_s": GAP_S,
        }
        out.update(self.extra)
        return out


def _sat(e: Event) -> dict[str, object]:
    return {"constraint": e.constraint, "contact": e.contact, "t_s": e.t_start_s}


def _bisect(ok: Callable[[float], bool], lo: float, hi: float, tol: float) -> float | None:
    """Smallest x in [lo, hi] with ok(x) (ok monotone), or None when ok(hi) fails."""
    if ok(lo):
        return lo
    if not ok(hi):
        return None
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi


def _scaled(c: SurfaceContact, sx: float, sy: float) -> SurfaceContact:
    cb = None
    if c.cop_bounds is not None:
        x0, x1, y0, y1 = c.cop_bounds
        cb = (x0 * sx, x1 * sx, y0 * sy, y1 * sy)
    return SurfaceContact(
        c.name,
        c.position,
        c.R_world_contact,
        c.half_length_x * sx,
        c.half_length_y * sy,
        c.mu,
        c.f_min,
        cb,
    )


def rescue_for(frame: Frame, xi_xy: np.ndarray, constraint: str | None, contact: str | None):
    """What keeps ξ_xy in the ankle set of ``frame`` (module docstring); units in the keys."""
    z_a = ankle_height(frame)
    m0 = capture_margin(frame, xi_xy, e_z=z_a)
    out: dict[str, object] = {
        "capture_margin_m": m0,
        "step_distance_m": None if m0 is None else max(0.0, -m0),
    }

    def inside(fr: Frame) -> bool:
        m = capture_margin(fr, xi_xy, e_z=z_a)
        return m is not None and m >= 0.0

    if constraint in ("friction", "torsion_upper", "torsion_lower"):
        mus = [c.mu for c in frame.contacts if c.mu is not None]
        mu0 = float(min(mus)) if mus else 0.0

        def with_mu(mu: float) -> Frame:
            return frame.replace(
                contacts=tuple(
                    c if isinstance(c, PointContact) and c.mu is None else c.with_mu(mu)
                    for c in frame.contacts
                )
            )

        out["mu_logged"] = mu0
        out["mu_required"] = _bisect(lambda mu: inside(with_mu(mu)), mu0, MU_MAX, 1e-4)
    elif constraint == "cop":
        c = next((c for c in frame.contacts if c.name == contact), None)
        if isinstance(c, SurfaceContact):
            others = [o for o in frame.contacts if o.name != contact]

            def sized(sx: float, sy: float) -> Frame:
                return frame.replace(contacts=tuple(others) + (_scaled(c, sx, sy),))

            L, W = 2 * c.half_length_x, 2 * c.half_length_y
            sx = _bisect(lambda s: inside(sized(s, 1.0)), 1.0, SIZE_MAX_SCALE, 1e-4 / L)
            sy = _bisect(lambda s: inside(sized(1.0, s)), 1.0, SIZE_MAX_SCALE, 1e-4 / W)
            out["foot_length_logged_m"] = L
            out["foot_width_logged_m"] = W
            out["foot_length_required_m"] = None if sx is None else sx * L
            out["foot_width_required_m"] = None if sy is None else sy * W
    return out


def _capture_lost(ft: np.ndarray, margin: np.ndarray, t_end: float | None) -> float | None:
    ok = np.array([m is not None and math.isfinite(m) for m in margin])
    m = np.where(ok, [x if x is not None else np.nan for x in margin], np.nan).astype(float)
    if t_end is None:
        r = runs(ft, ok & (m < 0))
        return float(ft[r[0][0]]) if r else None
    sel = ft <= t_end
    if not sel.any():
        return None
    idx = np.flatnonzero(sel)
    good = idx[ok[idx] & (m[idx] >= 0)]
    if not len(good):
        return float(ft[idx[0]])
    k = good[-1] + 1
    return float(ft[k]) if k <= idx[-1] else None


def _unloading(e: Event, events: Sequence[Event], t_fall: float) -> bool:
    """A tilting or twisting run that ended in lift-off before the fall, lifted until it.

    Its CoP swept to the edge (and with it the torsion rows, which shrink with
    f_z) because the load left the foot (the unloading foot of a sideways tip,
    just before it lifts): the fall did not go over that edge, so such a run is
    not the cause while another saturation carries on. Sliding is kept: a foot
    that slips away and then lifts is the classic friction fall.
    """
    if e.event not in ("tilting", "twisting"):
        return False
    return any(
        o.contact == e.contact
        and o.event == "lifting"
        and abs(o.t_start_s - e.t_end_s) <= GAP_S
        and o.t_start_s < t_fall <= o.t_end_s
        for o in events
    )


def autopsy_from(
    t_s: np.ndarray,
    com_z: np.ndarray,
    base_quat_wxyz: np.ndarray | None,
    states: Mapping[str, Sequence[ContactState]],
    frame_t_s: np.ndarray,
    capture_ankle_m: Sequence[float | None],
    frame_at: FrameAt | None = None,
    *,
    support_fz_N: np.ndarray | None = None,
    mass_kg: float | None = None,
    com_vz: np.ndarray | None = None,
) -> Autopsy:
    """The autopsy of one log (module docstring).

    Args:
        t_s: (N,) sample times [s] of the series; com_z (N,) [m]; base_quat_wxyz (N, 4).
        states: contact -> N :class:`ContactState` (active or not) at ``t_s``.
        frame_t_s: (M,) times of the analysed frames [s]; capture_ankle_m: their ankle
            capture margins [m] (None: no contact / empty set).
        frame_at: gives the frame and ξ_xy at a time, for the cause by capture loss and
            the rescue (None: those stay null).
        support_fz_N, mass_kg, com_vz: Σ f_z of the log's contacts [N] (NaN where not
            measured), the mass [kg] and the CoM's ż [m/s], for the fall rule's clause 2
            (:func:`fall_verdict`; None: not tested).
    """
    t = np.asarray(t_s, float)
    ft = np.asarray(frame_t_s, float)
    verdict = fall_verdict(
        t, com_z, base_quat_wxyz, support_fz_N=support_fz_N, mass_kg=mass_kg, com_vz=com_vz
    )
    t_fall, rule = verdict.t_s, verdict.rule
    fell = t_fall is not None
    t_end = math.inf if t_fall is None else t_fall
    events = contact_events(t, states)
    sats = [e for e in events if e.event != "lifting" and e.t_start_s <= t_end]
    first = _sat(sats[0]) if sats else None
    cm = list(capture_ankle_m)
    valid = [m for m, tt in zip(cm, ft) if m is not None and tt <= t_end]
    cm_min = float(min(valid)) if valid else None
    lost = _capture_lost(ft, np.array(cm, dtype=object), t_fall)
    cause: dict[str, object] = {"constraint": None, "contact": None, "t_s": None}
    extra: dict[str, object] = {"fall_basis": verdict.basis, "came_back_s": list(verdict.excused_s)}
    rescue: dict[str, object] = {}
    if fell:
        # the last safe sample before the fall (capture margin held from the frames)
        k = np.clip(np.searchsorted(ft, t, side="right") - 1, 0, max(len(ft) - 1, 0))
        cap_ok = np.array(
            [len(ft) > 0 and cm[j] is not None and cm[j] >= 0.0 for j in k], dtype=bool
        )
        sat_any = np.zeros(len(t), bool)
        for st in states.values():
            sat_any |= np.array([s.saturated and not s.lifting for s in st], bool)
        safe = cap_ok & ~sat_any & (t <= t_end)
        t_safe = float(t[np.flatnonzero(safe)[-1]]) if safe.any() else -math.inf
        cands = [e for e in sats if e.t_end_s > t_safe]
        kept = [e for e in cands if not _unloading(e, events, t_end)]
        cands = kept or cands
        if cands:
            e = min(cands, key=lambda e: (e.t_start_s, _TIE.get(e.constraint or "", 9)))
            cause = _sat(e)
            extra["cause_basis"] = "saturation"
            extra["cause_source"] = e.source
        elif lost is not None and frame_at is not None:
            got = frame_at(lost)
            if got is not None:
                fr = got[0]
                lim = limiting_constraint(
                    fr.replace(e_z=ankle_height(fr), tau_c=np.zeros(3)), got[1]
                )
                cause = {"constraint": lim.constraint, "contact": lim.contact, "t_s": lost}
                extra["cause_basis"] = "capture_loss"
        extra["last_safe_s"] = None if t_safe == -math.inf else t_safe
        t_c = cause["t_s"]
        extra["cause_lead_s"] = None if not isinstance(t_c, float) else t_end - t_c
        extra["capture_lead_s"] = None if lost is None else t_end - lost
        if frame_at is not None:
            rescue = _rescue(ft, cm, lost, t_end, cause, frame_at)
    return Autopsy(
        fell=fell,
        fall_time_s=t_fall,
        fall_rule=rule,
        cause=cause,
        first_saturation=first,
        capture_lost_s=lost,
        capture_margin_min_m=cm_min,
        rescue=rescue,
        events=tuple(events),
        extra=extra,
    )


def _rescue(ft, cm, lost, t_fall, cause, frame_at: FrameAt) -> dict[str, object]:
    t0 = lost
    if t0 is None:  # ξ never left the ankle set: no capture failure to undo
        return {}
    t1 = min(t_fall, t0 + RESCUE_HORIZON_S)
    sel = [j for j in range(len(ft)) if t0 <= ft[j] <= t1 and cm[j] is not None]
    if not sel:
        return {}
    j = min(sel, key=lambda j: cm[j])
    got = frame_at(float(ft[j]))
    if got is None:
        return {}
    fr, xi = got
    out: dict[str, object] = {"t_s": float(ft[j])}
    out.update(rescue_for(fr, xi, cause.get("constraint"), cause.get("contact")))  # type: ignore[arg-type]
    if cause.get("constraint") in ("friction", "torsion_upper", "torsion_lower"):
        # The μ of the worst frame alone can be too small (the state of that frame already
        # holds the slide's damage) or unreachable (by then the CoP limits, whatever μ):
        # take the largest μ that any frame of the window needs and can be helped by.
        best: tuple[float, float] | None = None
        for k in sel:
            g = frame_at(float(ft[k]))
            if g is None:
                continue
            mu = rescue_for(g[0], g[1], cause.get("constraint"), None).get("mu_required")
            if isinstance(mu, float) and (best is None or mu > best[0]):
                best = (mu, float(ft[k]))
        if best is not None:
            out["mu_required"], out["mu_required_t_s"] = best
    return out
