"""Hostile logs and foreign pages in a real headless browser (Chromium via Playwright).

* A log whose controller ``phase`` (and file name) is HTML renders it as text:
  the text is visible, no element is created, ``window.__pwned`` stays undefined.
* A page of another origin cannot open the viewer's websocket, and a page
  reached through a rebound name (``evil.example.com`` mapped to 127.0.0.1 by
  Chromium's resolver rules, so no traffic leaves loopback) is refused too;
  the same script on the viewer's own page connects (the check can fail).

Under ``CI`` a missing Chromium or Playwright fails these tests instead of
skipping them.
"""

from __future__ import annotations

import functools
import http.server
import json
import threading
from pathlib import Path

import pytest
from helpers import browser_context, first_scenario, require_browser, running_app, until

from server.playback_gui import folder_title

require_browser()  # under CI: fails when missing (tests/helpers.py)

DEMO = Path(__file__).resolve().parent.parent / "assets" / "demo" / "balance-push.mcap"
PHASE = "<img src=x onerror=window.__pwned=1>"
LOG_NAME = "<img src=y onerror=window.__pwned=2>.mcap"
EVIL = "evil.example.com"
VIEWPORT = {"width": 1100, "height": 800}
WS_OPEN_JS = """async ([url, proto]) => await new Promise((done) => {
    let ws;
    try { ws = new WebSocket(url, [proto]); } catch (e) { done("throw " + e); return; }
    ws.onopen = () => { ws.close(); done("open"); };
    ws.onerror = () => done("error");
    setTimeout(() => done("timeout"), 10000);
})"""


def _hostile_log(out: Path, seconds: float = 0.6) -> Path:
    """The first ``seconds`` of the demo log, controller phases 20-39 = :data:`PHASE`."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    with DEMO.open("rb") as f_in, out.open("wb") as f_out:
        r = make_reader(f_in)
        summary = r.get_summary()
        assert summary is not None
        w = Writer(f_out)
        w.start()
        schema_ids = {
            sid: w.register_schema(s.name, s.encoding, s.data) for sid, s in summary.schemas.items()
        }
        chan_ids = {
            cid: w.register_channel(
                c.topic, c.message_encoding, schema_ids[c.schema_id], c.metadata
            )
            for cid, c in summary.channels.items()
        }
        t0, k = None, 0
        for _schema, ch, m in r.iter_messages(log_time_order=True):
            if ch.topic != "/ecmp/meta":
                t0 = m.log_time if t0 is None else t0
                if m.log_time - t0 > seconds * 1e9:
                    continue
            data = m.data
            if ch.topic == "/ecmp/controller":
                msg = json.loads(data)
                if 20 <= k < 40:
                    msg["phase"] = PHASE
                k += 1
                data = json.dumps(msg).encode()
            w.add_message(chan_ids[ch.id], m.log_time, data, m.publish_time, m.sequence)
        w.finish()
    return out


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    logs = tmp_path_factory.mktemp("logs")
    _hostile_log(logs / LOG_NAME)
    with running_app(60, robot=False, log_dir=logs, out_dir=tmp_path_factory.mktemp("out")) as a:
        yield a


@pytest.fixture(scope="module")
def evil_site():
    """A plain page server on another port (the attacker's site)."""
    root = Path(__file__).resolve().parent  # any folder: the page is "/" (a listing)
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(root))
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    t = threading.Thread(target=httpd.serve_forever, daemon=True)
    t.start()
    yield httpd.server_address[1]
    httpd.shutdown()


@pytest.fixture(scope="module")
def context():
    rules = f"--host-resolver-rules=MAP {EVIL} 127.0.0.1"
    with browser_context(VIEWPORT, extra_args=(rules,)) as ctx:
        yield ctx


def test_html_in_a_log_phase_renders_as_text(context, app):
    session = app.open_log(LOG_NAME)
    k = next(i for i, f in enumerate(session.frames) if f.phase == PHASE)
    session.clock.seek_index(k)
    assert app.wait_idle(app.request_redraw(), timeout=60)
    page = context.new_page()
    try:
        page.goto(app.url)
        page.get_by_text("Connected").first.wait_for(timeout=30_000)
        # the status line ("phase: **…**") and the timeline legend show it as text
        status = page.get_by_text(f"phase: {PHASE}", exact=False)
        status.first.wait_for(state="visible", timeout=30_000)
        page.wait_for_timeout(1500)  # an injected <img src=x> would have errored by now
        assert page.evaluate("() => typeof window.__pwned") == "undefined"
        assert page.locator('img[src="x"], img[src="y"]').count() == 0
        assert page.get_by_text(PHASE, exact=False).count() >= 2  # status and legend
        # the folder title cuts the long name (server.playback_gui.folder_title); the
        # notes under it give it in full, as text
        page.get_by_text(folder_title(LOG_NAME), exact=True).first.wait_for(timeout=10_000)
        page.get_by_text(LOG_NAME, exact=True).first.wait_for(timeout=10_000)
        # the tooltip of the timeline keeps the phase as an attribute value
        assert page.locator(f'div[title^="{PHASE}"]').count() >= 1
    finally:
        page.close()
        app.close_playback()


def test_a_foreign_page_cannot_open_the_websocket(context, app, evil_site):
    port = app.server.get_port()
    proto = f"viser-v{__import__('viser').__version__}"
    page = context.new_page()
    try:
        page.goto(app.url)  # control: the viewer's own origin connects
        assert page.evaluate(WS_OPEN_JS, [f"ws://127.0.0.1:{port}", proto]) == "open"
        for site in (f"http://127.0.0.1:{evil_site}/", f"http://{EVIL}:{evil_site}/"):
            page.goto(site)
            assert page.evaluate("() => location.origin") == site.rstrip("/")
            assert page.evaluate(WS_OPEN_JS, [f"ws://127.0.0.1:{port}", proto]) == "error"
            assert page.evaluate(WS_OPEN_JS, [f"ws://localhost:{port}", proto]) == "error"
        # DNS rebinding: the attacker's name now points at the viewer's port
        resp = page.goto(f"http://{EVIL}:{port}/")
        assert resp is not None and resp.status == 403
        assert page.evaluate(WS_OPEN_JS, [f"ws://{EVIL}:{port}", proto]) == "error"
    finally:
        page.close()


def test_a_token_server_opens_with_its_url_only(context, tmp_path):
    with running_app(
        None, scenarios=first_scenario(), robot=False, log_dir=None, out_dir=tmp_path,
        token="tok-3f9a",
    ) as a:  # fmt: skip
        page = context.new_page()
        try:
            port = a.server.get_port()
            assert a.url == f"http://127.0.0.1:{port}/?token=tok-3f9a"
            resp = page.goto(f"http://127.0.0.1:{port}/")
            assert resp is not None and resp.status == 403
            # the printed URL works: its cookie carries the token to the client's websocket
            resp = page.goto(a.url)
            assert resp is not None and resp.status == 200
            page.get_by_text("Connected").first.wait_for(timeout=30_000)
            until(lambda: len(a.server.get_clients()) == 1, 30, "the browser tab as a client")
        finally:
            page.close()
