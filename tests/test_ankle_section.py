"""The ankle set's section: the law's logged (e_z, τ_c) (``controller.law``) when present,
else the commanded ones — one helper (``ecmp_viz.analysis.ankle_section``) for the
analysis, ``LogFrame.scenario_dict``, the viewer's markers and the figures.

The physical check: the ankle QP (eq. 64) finds e_ankle inside the feasible set at the
law's section, so the logged e_ankle must lie in the analysed ankle set. The QP's
contacts are those of the law's last build (rebuilt only when a contact moved by more than
``rebuild_m``), which :func:`ecmp_viz.figures.posthoc.law_contact_frames` replays on the
logged frames: exact when no rebuild falls between two logged frames. In experiments #1
and #4 the QP is built once, on frame 0 (the ankle-only push rebuilds it only once it is
falling); the roller board (~300 rebuilds) and the walk (feet lifting and landing
between logged frames) are not replayed exactly, so they are not checked here.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from ecmp_viz.analysis.ankle_section import ankle_section, section_summary
from ecmp_viz.analysis.capture import margin_in_polygon
from ecmp_viz.analysis.frame_analysis import FrameInput, analyze_frame
from ecmp_viz.geometry.contacts import SurfaceContact
from loaders.errors import LogWarning
from loaders.reader import LogReader

DEMO = Path(__file__).resolve().parents[1] / "assets" / "demo"

#: e_ankle inside the ankle set at the law's contacts and section [m]. DAQP solves the
#: QP (64) to a primal feasibility of ~1e-12 in its scaled metre units, and the set's
#: vertices are an exact projection of the same rows (rounding ~1e-15 m); measured:
#: ≥ −5e-15 m on the three logs below. 1e-9 m leaves six orders for rounding while a
#: wrong section misses by ≥ 1e-5 m (test_the_realised_section_is_not_the_qps).
TOL_INSIDE_M = 1e-9


def test_helper_prefers_the_law_and_falls_back_per_field_set():
    tau_cmd, tau_law = np.array([1.0, 2.0, 3.0]), np.array([-1.0, 0.5, 0.0])
    s = ankle_section(0.01, tau_cmd, -0.03, tau_law)
    assert (s.e_z, s.source, s.from_law) == (-0.03, "law", True)
    assert np.array_equal(s.tau_c, tau_law) and s.tau_c is not tau_law
    for e_law, t_law in ((None, tau_law), (-0.03, None), (math.nan, tau_law),
                         (-0.03, [0.0, math.nan, 0.0]), (None, None)):  # fmt: skip
        f = ankle_section(0.01, tau_cmd, e_law, t_law)
        assert (f.e_z, f.source) == (0.01, "commanded")
        assert np.array_equal(f.tau_c, tau_cmd)
    assert section_summary(["law", "law", None]) == {
        "source": "law",
        "frames": {"law": 2, "commanded": 0},
    }
    assert section_summary(["law", "commanded"])["source"] == "mixed"
    assert section_summary([None])["source"] is None


def _frames(name: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LogWarning)
        with LogReader(DEMO / name) as log:
            return log.meta, [log.frame(i) for i in range(len(log))]


def test_scenario_dict_viewer_and_analysis_use_the_law_section():
    """On a bundled log (schema 1.2) at hip/height frames, where the law's and the
    realised (e_z, τ_c) differ: scenario_dict's defaults, the viewer's marker height and
    the analysis's ankle set are at the law's; without ``controller.law`` (an older log)
    at the commanded ones, and the analysis says which."""
    from ecmp_viz.pipeline.analyze import frame_input
    from server.playback import PlaybackFrame
    from server.sources import playback_frame

    meta, frames = _frames("balance-push.mcap")
    hip = [
        f
        for f in frames
        if f.controller is not None
        and f.controller.phase == "hip_height"
        and np.abs(f.controller.tau_c_law_Nm - f.controller.tau_c_cmd_Nm).max() > 1.0
    ]
    assert len(hip) >= 5
    for f in hip[:: max(1, len(hip) // 5)]:
        c = f.controller
        d = f.scenario_dict(meta)
        assert d["e_z"] == c.e_z_law_m and d["tau_c"] == list(c.tau_c_law_Nm)
        pf = playback_frame(f, meta, "bp", frames[0].log_time_ns, autopsy=False)
        assert isinstance(pf, PlaybackFrame)
        assert pf.markers["ecmp_ankle"][2] == c.e_z_law_m
        assert pf.scenario.frame.e_z == c.e_z_law_m
        r = analyze_frame(frame_input(f, meta, "bp", None), autopsy=False, per_kind=False)
        assert r.ankle_section_source == "law"
        assert r.per_kind_section is not None
        assert r.per_kind_section[0] == c.e_z_law_m
        assert np.array_equal(r.per_kind_section[1], c.tau_c_law_Nm)
        old = replace(f, controller=replace(c, tau_c_law_Nm=None, e_z_law_m=None))
        d_old = old.scenario_dict(meta)
        assert d_old["e_z"] == c.e_z_cmd_m and d_old["tau_c"] == list(c.tau_c_cmd_Nm)
        r_old = analyze_frame(frame_input(old, meta, "bp", None), autopsy=False, per_kind=False)
        assert r_old.ankle_section_source == "commanded"
        assert r_old.per_kind_section is not None
        assert r_old.per_kind_section[0] == c.e_z_cmd_m


def _support_points(inp: FrameInput) -> list[np.ndarray]:
    """Per active contact, the points that bound its constraints: the CoP box corners of a
    surface contact, the position of a point contact (world) [m]."""
    return [
        c.cop_corners_world if isinstance(c, SurfaceContact) else c.position[None, :]
        for c in inp.frame.contacts
    ]


@pytest.fixture(scope="module", params=["balance-push", "balance-push-ankle", "multi-contact"])
def law_log(request):
    """(name, per law frame: (i, e_ankle, margin at the logged contacts, margin at the
    law's contacts, contact drift since the law's build [m], the input at the law's
    contacts))."""
    from ecmp_viz.figures.posthoc import law_contact_frames
    from ecmp_viz.pipeline.figure_logs import read_log_series

    s = read_log_series(DEMO / f"{request.param}.mcap")
    built = law_contact_frames(s)
    rows, unknown = [], []
    for i, inp in enumerate(s.inputs):
        if not (np.isfinite(s.e_z_law[i]) and np.isfinite(s.tau_c_law[i]).all()):
            continue  # the law did not run at this frame
        if not inp.frame.contacts:
            continue  # no contact loaded (the ankle-only push, falling): no set to test
        if built[i] < 0:
            unknown.append(i)
            continue  # the law rebuilt on a contact pose the log does not give
        law_in = s.inputs[int(built[i])]
        law_fr = law_in.frame
        assert inp.controller is not None
        assert inp.controller.ankle_section is not None
        assert inp.controller.ankle_section.from_law
        e = s.e_ankle_xy[i]
        r = analyze_frame(inp, autopsy=False, per_kind=False)  # as `analyze` does
        assert r.ankle_section_source == "law"
        at_law = replace(inp, frame=inp.frame.replace(contacts=law_fr.contacts))
        rl = analyze_frame(at_law, autopsy=False, per_kind=False)
        names = [c.name for c in inp.frame.contacts]
        law_names = [c.name for c in law_fr.contacts]
        assert set(names) <= set(law_names), (i, names, law_names)
        # a contact the law had reads unloaded in the log (law_contact_frames): the
        # logged set is not the law's, its "drift" is unbounded
        drift = np.inf
        if names == law_names:
            drift = max(
                float(np.linalg.norm(a - b, axis=1).max())
                for a, b in zip(_support_points(inp), _support_points(law_in))
            )
        rows.append((i, e, margin_in_polygon(r.ankle, e), margin_in_polygon(rl.ankle, e), drift,
                     at_law))  # fmt: skip
    # only while the ankle-only push rocks on one foot before its fall
    assert unknown == [] or (request.param == "balance-push-ankle" and s.t_s[unknown[0]] >= 1.7)
    return request.param, s, rows


def test_e_ankle_lies_in_the_ankle_set_at_the_laws_section(law_log):
    """At every frame where the law ran: e_ankle (the QP's answer) inside the ankle set
    the analysis computes at the law's (e_z, τ_c), with the law's contacts, within
    TOL_INSIDE_M. An empty set means the QP had no feasible point there (the law then
    falls back on the support polygon, recovery.py): that happens only in the
    ankle-only push, after it has started to fall (the fall rule fires at 2.19 s)."""
    name, s, rows = law_log
    assert len(rows) >= 150  # half of the 300-400 frames; the ankle-only push falls at 2.19 s
    empty = [i for i, _, _, m, _, _ in rows if m is None]
    margins = np.array([m for _, _, _, m, _, _ in rows if m is not None])
    assert margins.min() >= -TOL_INSIDE_M, (name, margins.min())
    if name == "balance-push-ankle":
        # within 0.6 s of the fall rule (2.19 s), while it rocks on one foot
        assert 0 < len(empty) <= 40 and min(s.t_s[i] for i in empty) >= 2.19 - 0.6, empty
    else:
        assert empty == []


def test_e_ankle_at_the_logged_contacts_within_their_drift(law_log):
    """What ``analyze`` reports (the logged contacts of the frame): e_ankle inside the
    ankle set up to how far the contacts' CoP corners moved since the law built its QP
    (measured drift ≤ 1.8 mm; misses ≤ drift − 1.7e-5 m). A looser, geometric bound: the
    set's edges are set by the contact corners, which moved by at most that much."""
    name, s, rows = law_log
    worst = -np.inf
    unloaded = [i for i, _, _, _, drift, _ in rows if not np.isfinite(drift)]
    # frames where a sole the law had reads unloaded: exp. #1 has 2 % of them (1.09 s:
    # MuJoCo's normal force on the wedge foot is 0 N for one tick, 196 N before and 298 N
    # after; 1.46-1.48 s: 0 N for 25 ms as the posture task starts taking the lean back),
    # the ankle-only push has them while it rocks on one foot before falling
    if name == "balance-push":
        assert len(unloaded) <= 0.02 * len(rows), unloaded
    elif name == "balance-push-ankle":
        assert unloaded and min(s.t_s[i] for i in unloaded) >= 1.7, unloaded
    else:
        assert unloaded == []
    for i, _, m, m_law, drift, _ in rows:
        if not np.isfinite(drift):
            continue
        if m_law is None:
            assert m is None, (name, i)
            continue
        assert m is not None and m >= -(drift + TOL_INSIDE_M), (name, i, m, drift)
        worst = max(worst, -m)
    assert worst < 2.5e-3


@pytest.mark.parametrize("law_log", ["balance-push"], indirect=True)
def test_the_realised_section_is_not_the_qps(law_log):
    """The control that makes the test above discriminate: with the logged realised
    (e_z, τ_c) instead of the law's, at the same law contacts, e_ankle falls outside the
    ankle set at the hip/height frames of experiment #1 (it need not lie inside it; run on
    that log only)."""
    _, _, rows = law_log
    misses = []
    for _i, e, _, _m, _, at_law in rows:
        assert at_law.controller is not None
        ctl = replace(at_law.controller, e_z_law=None, tau_c_law=None)
        r = analyze_frame(replace(at_law, controller=ctl), autopsy=False, per_kind=False)
        assert r.ankle_section_source == "commanded"
        m = margin_in_polygon(r.ankle, e)
        misses.append(np.inf if m is None else -m)
    assert sum(x > 1e-5 for x in misses) >= 10 and max(misses) > 1e-4, sorted(misses)[-5:]


def test_live_view_uses_the_law_section():
    """The live session's frame (the viewer's sets) and its ankle/nominal markers are at
    the law's (e_z, τ_c) the balance law reports, which differ from the realised command
    once the push makes the law cut the posture torque or lower e_z."""
    from ecmp_viz.sim.live import LiveSession
    from server.live_gui import snapshot_frame

    s = LiveSession("balance-push")
    s.advance(0.02)
    s.push(150.0, 180.0, 0.1)
    differ = 0
    for _ in range(10):
        snap = s.advance(0.03)
        assert snap.tau_c_law is not None and snap.e_z_law is not None
        fr = snap.frame()
        assert fr.e_z == snap.e_z_law and np.array_equal(fr.tau_c, snap.tau_c_law)
        pf = snapshot_frame(snap)
        assert pf.markers["ecmp_ankle"][2] == snap.e_z_law
        assert pf.markers["ecmp_cmd"][2] == snap.e_cmd[2]
        differ += bool(np.abs(snap.tau_c_law - snap.tau_c_cmd).max() > 1e-6)
    assert differ >= 1
