"""The timeline's window, keys and the page bridge (server/timeline.py, server/bridge.py)."""

from __future__ import annotations

import gzip
import http
import socket
import time
from urllib.parse import quote

import numpy as np
import pytest

from server.bridge import CMD_PATH, SCRIPT_PATH, ClientBridge, inject_script
from server.timeline import (
    KEYS,
    TimeWindow,
    cursor_state_html,
    key_command,
    parse_fraction,
    parse_time,
    parse_zoom,
)


def test_window_maps_fractions_linearly_and_zooms_about_the_pointer():
    w = TimeWindow.full(2.0, 6.0)
    assert w.time_at(0.25) == pytest.approx(3.0)
    z = w.zoom(0.25, 2.0)  # twice as narrow, the time under the pointer stays put
    assert z.b - z.a == pytest.approx(2.0)
    assert z.time_at(0.25) == pytest.approx(3.0)
    assert z.zoomed and not w.zoomed
    out = z.zoom(0.25, 0.1)  # zooming out never leaves the span
    assert (out.a, out.b) == (2.0, 6.0)
    deep = w
    for _ in range(100):
        deep = deep.zoom(0.9, 2.0)
    assert deep.b - deep.a == pytest.approx(4.0e-3)  # MIN_FRACTION of the span
    assert 2.0 <= deep.a and deep.b <= 6.0
    moved = z.centred_on(5.9)
    assert moved.a <= 5.9 <= moved.b and moved.b - moved.a == pytest.approx(2.0)
    assert z.reset() == w


def test_keys_and_arguments():
    assert key_command("Space") == ("toggle", 0)
    assert key_command("shift+left") == ("step", -10)
    assert key_command("right") == ("step", 1)
    assert set(KEYS) >= {"space", "left", "right", "shift+left", "shift+right", "home", "end"}
    with pytest.raises(KeyError):
        key_command("delete")
    assert parse_fraction("1.7") == 1.0 and parse_fraction("-2") == 0.0
    for bad in ("nan", "inf", "x"):
        with pytest.raises(ValueError):
            parse_fraction(bad)
    assert parse_zoom("0.5:in") == ("in", 0.5)
    assert parse_zoom("reset") == ("reset", 0.5)
    with pytest.raises(ValueError):
        parse_zoom("0.5:sideways")


def test_cursor_state_is_escaped_numbers():
    html = cursor_state_html(1.5, TimeWindow.full(0.0, 4.0))
    assert 'data-ecmp-now="1.500000"' in html and 'data-ecmp-win="0.000000 4.000000"' in html


def test_script_tag_goes_first_into_head():
    page = b"<!doctype html><html><head><title>x</title></head><body></body></html>"
    out = inject_script(page)
    assert out.index(SCRIPT_PATH.encode()) < out.index(b"<title>")
    assert inject_script(b"no head") == b"no head"


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    from server.app import start

    a = start(port=_port(), robot=False, out_dir=tmp_path_factory.mktemp("out"))
    assert a.wait_idle(timeout=30)
    yield a
    a.stop()


def test_commands_need_the_tabs_secret(app):
    b: ClientBridge = app.bridge
    r = b.handle(f"{CMD_PATH}?c=0&s=guess&k=key&a=space")
    assert r is not None and r.status_code == http.HTTPStatus.FORBIDDEN
    r = b.handle(f"{CMD_PATH}?c=x&s=guess&k=key&a=space")
    assert r is not None and r.status_code == http.HTTPStatus.BAD_REQUEST
    js = b.handle(SCRIPT_PATH)
    assert js is not None and js.status_code == 200 and b"__ecmpSend" in js.body
    assert b.handle("/index.html") is None  # viser's own


def test_index_html_carries_the_script_through_the_real_server(app):
    import urllib.request

    req = urllib.request.Request(
        f"http://127.0.0.1:{app.server.get_port()}/", headers={"Accept-Encoding": "gzip"}
    )
    with urllib.request.urlopen(req, timeout=10) as resp:
        body = resp.read()
        if resp.headers.get("Content-Encoding") == "gzip":
            body = gzip.decompress(body)
    assert f'<script src="{SCRIPT_PATH}"></script>'.encode() in body


def test_keys_seek_and_zoom_drive_the_playback(app):
    from server.playback import sweep_frames

    session = app.load_playback(sweep_frames(app.scenario), name="sweep", prefetch=False)
    b = app.bridge
    secret = "s3cret"
    b._secrets[99] = secret  # a registered tab (the browser tests use real ones)  # noqa: SLF001
    app._tab = lambda _cid: app.default  # tab 99 is the headless session (no browser here)

    def cmd(kind: str, arg: str) -> None:
        n = b.handled
        r = b.handle(f"{CMD_PATH}?c=99&s={secret}&k={kind}&a={quote(arg)}")
        assert r is not None and r.status_code == http.HTTPStatus.NO_CONTENT
        t_end = time.monotonic() + 10
        while b.handled == n and time.monotonic() < t_end:
            time.sleep(0.01)

    c = session.clock
    cmd("key", "right")
    assert c.index == 1
    cmd("key", "shift+right")
    assert c.index == 11
    cmd("key", "shift+left")
    cmd("key", "left")
    assert c.index == 0  # keys clamp at the ends, never wrap
    cmd("key", "left")
    assert c.index == 0
    cmd("key", "end")
    assert c.index == len(c) - 1
    cmd("key", "home")
    cmd("key", "space")
    assert c.playing
    cmd("key", "space")
    assert not c.playing
    t0, t1 = float(c.times[0]), float(c.times[-1])
    cmd("seek", "0.5")
    i = int(np.searchsorted(c.times, t0 + 0.5 * (t1 - t0), side="right")) - 1
    assert c.index == i
    panel = app.playback_panel
    cmd("zoom", "0.5:in")
    assert panel.window.b - panel.window.a == pytest.approx((t1 - t0) / 1.25)
    assert all(h.scales["x"]["range"] == (panel.window.a, panel.window.b) for h in panel.plots)
    cmd("seek", "0.0")  # a fraction of the zoomed window
    assert c.t == pytest.approx(c.times[c.index]) and c.times[c.index] <= panel.window.a + 1e-9
    cmd("zoom", "reset")
    assert not panel.window.zoomed
    # the "now" cursor is no series: every plot holds time + its own data columns only
    for h in panel.plots:
        assert all(s.get("label") != "now" for s in h.series)
        assert len(h.data) == len(h.series)
    # an event's start (the events rows): the nearest frame, paused
    c.playing = True
    t_ev = float(c.times[7]) + 0.3 * float(c.times[8] - c.times[7])
    cmd("seekt", f"{t_ev:.6f}")
    assert c.index == 7 and not c.playing
    cmd("seekt", f"{float(c.times[7]) + 0.7 * float(c.times[8] - c.times[7]):.6f}")
    assert c.index == 8
    cmd("seekt", "nan")  # refused (logged), the clock stays
    assert c.index == 8
    app.close_playback()


def test_parse_time_refuses_non_numbers():
    assert parse_time(" 1.25 ") == 1.25
    for bad in ("nan", "inf", "-inf", "x", ""):
        with pytest.raises(ValueError):
            parse_time(bad)


def test_events_rows_are_seek_targets():
    """Each event's bar carries its start time; each row is a time axis of the window."""
    import html
    import re

    from ecmp_viz.analysis.events import Event
    from server.autopsy_view import events_html

    evs = [
        Event("left<sole>", "tilting", 0.84, 2.26, "cop", "wrench"),
        Event("right_sole", "sliding", 1.5, 1.75, "friction", "wrench"),
    ]
    out = events_html(evs, 0.0, 4.0, 1.0, cause=("sliding", "right_sole", 1.6))
    assert re.findall(r'data-ecmp-seek-t="([^"]+)"', out) == ["0.840000", "1.500000", "1.600000"]
    assert out.count('data-ecmp-bar="events"') == 2  # one row per contact
    assert "left<sole>" not in out and html.escape("left<sole>") in out
    # the bar of an event starts at its start's fraction of the window
    m = re.search(r'data-ecmp-seek-t="1.500000"[^>]*left:([0-9.]+)%', out)
    assert m is not None and float(m.group(1)) == pytest.approx(100 * 1.5 / 4.0, abs=1e-3)
    # zoomed to [1.0, 2.0] s: the bars stay inside the row (clipped), the one outside goes
    z = events_html(evs + [Event("right_sole", "lifting", 3.0, 3.5, None, "wrench")], 1.0, 2.0, 1.5)
    spans = [
        (float(a), float(b)) for a, b in re.findall(r"left:([0-9.]+)%;width:([0-9.]+)%;min", z)
    ]
    assert spans and all(a >= 0 and a + b <= 100 + 1e-6 for a, b in spans)
    assert 'data-ecmp-seek-t="3.000000"' not in z
