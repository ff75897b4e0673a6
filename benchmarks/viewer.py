"""Viewer benchmark (server side): frame change and what-if slider change to updated scene.

Issue 7's speed targets: frame change → scene update ≤ 30 ms p95 during
playback with the sets shown (cached, not recomputed), and slider change →
updated sets ≤ 100 ms p95. Measured through the app's real path: a request
to the render worker, which computes or fetches the sets, updates every
scene handle inside ``server.atomic()`` and the panels, until the worker
reports the redraw done. Wall times with ``time.perf_counter``.

Sequence: the five bundled scenarios, each swept in e_z from 0.3 to -0.5 m
(41 frames each, 205 frames, contact sets switching between scenarios).

* **playback, cached**: every frame's sets prefetched; step through all
  frames (in a shuffled order, twice) and time each redraw.
* **baseline, recompute**: the same frames with the sets recomputed at every
  frame change (what a viewer without the cache does), same process.
* **slider**: e_z overrides with values never seen before (no cache hit),
  each a full recomputation of every set plus the redraw; the bare
  ``compute_sets`` time of the same frames is the ratio's baseline.

``--browser`` connects a headless Chromium (/usr/bin/chromium) so the
messages are also serialised and sent to a client while measuring.

``--log PATH`` plays a log instead (e.g. ``assets/demo/balance-push.mcap``:
robot posed per frame, logged markers, push arrow, at 50 Hz).

``--browser-latency N`` measures in Chromium what a user sees: the time from
the input event in the page (a keydown on the e_z slider's thumb; the →
key of the timeline) to the first animation frame after the redraw it
caused reached the page, i.e. after the text that redraw writes (the
Numbers panel's "e_z = …", the status line's "frame k/n") appeared; viser
sends a redraw's scene update before that text over the one websocket, so
that frame draws the new scene. N trials each (≥ 30): slider = an unseen
e_z value every trial (sets recomputed), frame step = the next frame of a
prefetched e_z sweep (sets cached). Baseline: the page's idle animation
frame interval (nothing can show sooner than the next frame). A canvas
pixel comparison was tried and dropped: with software WebGL the sampled
canvas changes by itself between frames (a no-op key "changed" 5/5).
Goal: ≤ 100 ms p95. ``where_p50_ms`` splits each latency with wall-clock
stamps of the server (the tab's render worker: request, sets ready, every
message queued) against the page's keydown: key to server, sets, draw and
send, server to the text in the page, text to the frame. Where a frame's time
goes: ``frame_interval_rendering_*`` re-render the scene continuously (viser
renders on demand) and time the page's frames, for our scene and for an
empty viser scene in the same page setup (the floor of any latency here: with
software WebGL the page's compositor reads every WebGL frame back, and the
main thread waits for it).

``--render-breakdown`` (issue 14): what each layer of our scene costs the page to
draw. The app as for --browser-latency (double_support, e_z = 0.3 m, robot, same
viewport); in the page, the three.js renderer (caught through
``scene.onBeforeRender``) draws the scene synchronously (``render`` + a 1-pixel
``readPixels``, which waits for the software rasteriser) with everything shown and
with one layer hidden (three.js ``visible`` only, nothing sent to the server), in
interleaved pairs so other processes' load hits both alike; per layer the ms it
costs (median of the pairs' differences), that over an empty viser scene's draw
timed the same way in the same process, and what it holds (objects, triangles,
transparent and double-sided objects, material types; draw calls of the scene).
``--toon-colors`` measures the colours of server/flat_material.py.

``--live SECONDS`` measures the live MuJoCo session instead: the
``balance-push`` scenario (one 103 N push in the middle) shown in the scene
for SECONDS with the runner in a child process and then in a thread of the
server; reports the real-time factor (simulated / wall time), the wall time
dropped to stay real-time, the snapshots and redraws per second, and the
CPU real-time factor (simulated / CPU seconds of the simulation thread: what
one idle core would give, independent of other processes' load).

``--long-log PATH`` (issue 17.2) opens a long log through the app's playback
path (``App.play_file``: :class:`server.sources.LazyFrames`, the reader's index
from the summary, chunks decoded on demand; the overview, capture margins and
sets filled in by background workers, nearest the cursor first) and reports: the
time to the first frame drawn by the render worker, the seek-to-redrawn time of
random frames (p50/p95), what the workers filled meanwhile, the peak RSS of this
process (the server), and the eager reader's open of the same file (every chunk
decompressed and CRC-checked) as the ratio's baseline; ``--old-path`` also times the
eager load it replaces (``frames_from_log`` + ``load_playback``, every frame built
at open; minutes, GBs). ``--long-log 10min``
writes a synthetic 10-minute 1 kHz log first (``tests/synthetic.py``; several
minutes). Server side (no browser connected).

Run: ``python benchmarks/viewer.py [--repeat 2] [--slider 80] [--browser] [--log PATH]``,
``python benchmarks/viewer.py --browser-latency 40``,
``python benchmarks/viewer.py --render-breakdown`` or
``python benchmarks/viewer.py --live 10 --browser``,
or ``python benchmarks/viewer.py --long-log PATH|10min [--seeks 100]``.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import json
import os
import random
import socket
import sys
import time
from contextlib import ExitStack
from pathlib import Path

import numpy as np

from ecmp_viz.geometry.sets import compute_sets
from server.app import App
from server.flat_material import RENDERER_JS
from server.playback import SetsCache, sweep_frames
from server.playback_gui import frame_label
from server.scene import SET_NAMES
from server.whatif import Overrides, apply_overrides


class _NoCache(SetsCache):
    """Recompute on every request (the baseline)."""

    def get(self, i: int):  # type: ignore[override]
        f = self._frames[i]
        t0 = time.perf_counter()
        s = self._compute(f.scenario)
        return s, time.perf_counter() - t0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _stats(xs: list[float]) -> dict[str, float]:
    a = np.asarray(xs) * 1e3
    return {
        "n": int(a.size),
        "p50_ms": round(float(np.percentile(a, 50)), 3),
        "p95_ms": round(float(np.percentile(a, 95)), 3),
        "max_ms": round(float(a.max()), 3),
    }


def _time_frames(app: App, order: list[int]) -> list[float]:
    session = app.session
    assert session is not None
    out = []
    for i in order:
        session.clock.seek_index(i)
        t0 = time.perf_counter()
        ticket = app.request_redraw()
        if not app.wait_idle(ticket, timeout=30):
            raise RuntimeError("redraw timed out")
        out.append(time.perf_counter() - t0)
        if app.current is None or app.current.index != i:
            raise RuntimeError(f"frame {i} was not drawn")
    return out


def _connect_browser(stack: ExitStack, url: str) -> None:
    from playwright.sync_api import sync_playwright

    p = stack.enter_context(sync_playwright())
    from server.headless import launch_context

    ctx = launch_context(p, {"width": 1000, "height": 620})
    stack.callback(ctx.close)
    page = ctx.new_page()
    page.goto(url)
    page.wait_for_selector("canvas", timeout=30_000)
    page.get_by_text("Connected").first.wait_for(timeout=30_000)


def _live(app: App, seconds: float, process: bool) -> dict[str, object]:
    """Run the live session for ``seconds`` and report its pacing."""
    app.live.process = process
    app.live.start("balance-push")
    time.sleep(0.5)  # start-up (the first chunks build the controllers)
    r = app.live.runner
    assert r is not None
    base = r.call("stats")
    v0, t0 = app.current.version if app.current else 0, time.monotonic()
    time.sleep(seconds / 2)
    app.live.push(102.7, 180.0, 0.5)
    time.sleep(seconds / 2)
    st = r.call("stats")
    wall = time.monotonic() - t0
    draws = (app.current.version if app.current else 0) - v0
    fell = bool(app.live.snapshot is not None and app.live.snapshot.fallen)
    app.live.stop()
    sim = st.sim_s - base.sim_s
    cpu = st.cpu_s - base.cpu_s
    return {
        "runner": "child process" if process else "thread",
        "seconds": round(wall, 2),
        "rtf": round(sim / max(st.wall_s - base.wall_s, 1e-9), 3),
        "dropped_s": round(st.dropped_s - base.dropped_s, 3),
        "cpu_rtf": round(sim / max(cpu, 1e-9), 3),
        "snapshots_per_s": round((st.snapshots - base.snapshots) / wall, 1),
        "redraws_per_s": round(draws / wall, 1),
        "fell": fell,
    }


def _write_long_log(minutes: float) -> str:
    import sys
    import tempfile
    from pathlib import Path

    # the synthetic-log fixture lives with the tests (tests/synthetic.py)
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from synthetic import synthetic_meta, synthetic_tick

    from loaders.writer import LogWriter

    path = Path(tempfile.mkdtemp(prefix="ecmp-long-")) / f"long_{minutes:g}min.mcap"
    ticks = [synthetic_tick(i) for i in range(2000)]
    with LogWriter(path, synthetic_meta(rate_hz=1000.0)) as w:
        for i in range(int(minutes * 60_000)):
            w.write_tick(i * 1_000_000, **ticks[i % len(ticks)])
    return str(path)


def long_log(spec: str, seeks: int, old_path: bool = False) -> dict[str, object]:
    """Open / seek / memory of a long log through the app's real playback path.

    ``App.play_file`` (what the viewer's log menu calls: ``load_any`` → the lazy
    :class:`server.sources.LazyFrames` for a long log → ``load_playback``: panel,
    timeline, plots, traces), then the render worker's first redraw: the time to the
    first frame drawn. Seeks: random frames through ``_time_frames`` (clock seek →
    render worker → frame + sets + scene update, as the scrubber does) while the
    background workers fill the overview, margins and sets nearest the cursor. The
    baseline, same process and file: the eager reader's open (every chunk decoded),
    the first step of the eager playback load this replaces.
    """
    import os
    import resource
    import warnings

    from loaders.reader import LogReader

    path = _write_long_log(float(spec[:-3])) if spec.endswith("min") else spec
    rng = random.Random(0)
    with warnings.catch_warnings(), ExitStack() as stack:
        warnings.simplefilter("ignore")
        app = App(port=_free_port(), robot=True)
        stack.callback(app.stop)
        app.wait_idle(timeout=30)
        rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        t0 = time.perf_counter()
        session = app.play_file(Path(path))
        t_loaded = time.perf_counter() - t0
        if not app.wait_idle(app.request_redraw(), timeout=60):
            raise RuntimeError("first frame not drawn")
        t_first = time.perf_counter() - t0
        if app.current is None or app.current.index != 0:
            raise RuntimeError("frame 0 was not drawn")
        frames = session.frames
        lazy = type(frames).__name__
        order = [rng.randrange(len(frames)) for _ in range(seeks)]
        seek = _time_frames(app, order)
        time.sleep(2.0)
        done = getattr(frames, "derived_done", None)
        overview = len(session.overview)
        computed = session.cache.computed
        errors = len(session.cache.errors) + len(getattr(frames, "errors", {}))
        rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        app.close_playback()
        t0 = time.perf_counter()
        with LogReader(path) as eager:
            n_eager = len(eager)
        t_eager = time.perf_counter() - t0
        old: dict[str, object] = {}
        if old_path:  # the eager playback load this replaces: every frame built at open
            from server.sources import frames_from_log

            t0 = time.perf_counter()
            loaded = frames_from_log(path)
            app.load_playback(loaded.frames, name=loaded.name, log=loaded, prefetch=False)
            ok = app.wait_idle(app.request_redraw(), timeout=600)
            old = {
                "old_path_first_frame_drawn_s": round(time.perf_counter() - t0, 3),
                "old_path_drawn": ok,
                "old_path_peak_rss_MB": round(
                    resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1
                ),
            }
            old["old_vs_new_first_frame"] = round(
                float(old["old_path_first_frame_drawn_s"]) / t_first,
                1,  # type: ignore[arg-type]
            )
    sk = _stats(seek)
    return {
        "log": path,
        "file_MB": round(os.path.getsize(path) / 1e6, 1),
        "log_frames": n_eager,
        "playback_frames": len(frames),
        "frames_type": lazy,
        "play_file_s": round(t_loaded, 3),
        "first_frame_drawn_s": round(t_first, 3),
        "open_eager_reader_s (baseline)": round(t_eager, 3),
        "first_frame_vs_eager_open": round(t_eager / t_first, 1),
        "seek_redraw": sk,
        "filled_during_seeks": {
            "overview_frames": overview,
            "margins": done,
            "sets": computed,
            "errors": errors,
        },
        "peak_rss_MB": round(rss_mb, 1),
        "rss_before_open_MB": round(rss0, 1),
        "targets": {"first_frame_s": 2.0, "seek_p95_ms": 100.0, "rss_MB": 1024},
        "meets_targets": t_first <= 2.0 and sk["p95_ms"] <= 100.0 and rss_mb <= 1024,
        **old,
    }


#: Page instrumentation for --browser-latency (added before the page's own scripts).
#: ``__latArm(text)``: resolves with the times [ms, page clock] from the next keydown to
#: ``text`` appearing in the page and to the first animation frame after that: the text the redraw
#: caused by that key writes (the Numbers panel, the playback status). viser sends the
#: scene update of a redraw before that text (one websocket, in order), so the scene
#: is updated in that frame.
_LATENCY_JS = """
(() => {
  window.__latArm = (text, timeoutMs) => new Promise((resolve) => {
    let tKey = null, done = false;
    const finish = (v) => { if (!done) { done = true; obs.disconnect(); resolve(v); } };
    let tDom = -1;
    const onKey = () => { if (tKey === null) tKey = performance.now(); };
    window.addEventListener("keydown", onKey, { capture: true, once: true });
    const check = () => {
      if (tKey !== null && document.body.textContent.includes(text)) {
        obs.disconnect();
        tDom = performance.now() - tKey;
        requestAnimationFrame(() => finish([tDom, performance.now() - tKey, performance.timeOrigin + tKey]));
      }
    };
    const obs = new MutationObserver(check);
    obs.observe(document.body, { subtree: true, childList: true, characterData: true });
    setTimeout(() => finish([-1, -1, -1]), timeoutMs);
  });
  window.__frames = [];
  const frame = () => {
    window.__frames.push(performance.now());
    if (window.__frames.length > 600) window.__frames.splice(0, 300);
    requestAnimationFrame(frame);
  };
  requestAnimationFrame(frame);
})();
"""


class _Stamps:
    """Server-side wall-clock stamps (``time.time()``, the page's clock too) of one tab's redraws.

    Wraps the tab's render worker: ``request`` (the GUI callback or the key
    command reached the server) and the job (start = sets looked up or
    computed, ``draw`` entered = sets ready, job end = every scene and panel
    message queued).
    """

    def __init__(self, tab: object) -> None:
        self.req: list[float] = []
        self.start: list[float] = []
        self.drawn: list[float] = []
        self.end: list[float] = []
        worker = tab._worker  # type: ignore[attr-defined]  # noqa: SLF001 - benchmark probe
        req, job, draw = worker.request, worker._job, tab.draw  # type: ignore[attr-defined]  # noqa: SLF001

        def request() -> int:
            self.req.append(time.time())
            return int(req())

        def run() -> None:
            self.start.append(time.time())
            job()
            self.end.append(time.time())

        def drawn(*a: object, **kw: object) -> object:
            self.drawn.append(time.time())
            return draw(*a, **kw)

        worker.request, worker._job, tab.draw = request, run, drawn  # type: ignore[attr-defined]  # noqa: SLF001

    def after(self, xs: list[float], t0: float) -> float:
        """The first stamp of ``xs`` at or after ``t0`` (nan: none)."""
        later = [x for x in xs if x >= t0]
        return min(later) if later else float("nan")


def _latency_trials(page, press, expected, trials: int, stamps: _Stamps) -> dict[str, object]:
    """``trials`` times: arm on ``expected(k)`` (the text trial k's redraw writes),
    ``press()`` the key, read the keydown-to-frame latency and where it went."""
    lat, dom, missed = [], [], 0
    parts: dict[str, list[float]] = {
        "key_to_server": [],
        "server_sets": [],
        "server_draw_send": [],
        "server_to_text_in_page": [],
        "text_to_frame": [],
    }
    for k in range(trials):
        page.wait_for_timeout(300)  # the previous update has settled
        page.evaluate(
            "([t, ms]) => { window.__latP = window.__latArm(t, ms); }", [expected(k), 10_000]
        )
        press()
        t_dom, t_frame, epoch_key = (float(x) for x in page.evaluate("window.__latP"))
        if t_frame < 0:
            missed += 1
            continue
        lat.append(t_frame / 1e3)
        dom.append(t_dom / 1e3)
        t_key = epoch_key / 1e3
        t_req = stamps.after(stamps.req, t_key - 0.005)
        t_start = stamps.after(stamps.start, t_req)
        t_drawn = stamps.after(stamps.drawn, t_start)
        t_end = stamps.after(stamps.end, t_drawn)
        parts["key_to_server"].append(t_req - t_key)
        parts["server_sets"].append(t_drawn - t_req)
        parts["server_draw_send"].append(t_end - t_drawn)
        parts["server_to_text_in_page"].append(t_key + t_dom / 1e3 - t_end)
        parts["text_to_frame"].append((t_frame - t_dom) / 1e3)
    out: dict[str, object] = dict(_stats(lat)) if lat else {"n": 0}
    out["missed"] = missed
    out["keydown_to_text_in_page"] = _stats(dom) if dom else {"n": 0}
    out["where_p50_ms"] = {
        k: round(float(np.nanpercentile(np.asarray(v) * 1e3, 50)), 1) for k, v in parts.items() if v
    }
    return out


#: Re-render the scene continuously for ``secs`` (viser renders on demand) and
#: record the page's animation frames: the time one frame of this scene takes.
_FRAME_COST_JS = """
(secs) => new Promise((resolve) => {
  const t0 = performance.now(), ts = [];
  const tick = () => {
    window.__viserMutable.requestRender();
    if (performance.now() - t0 < secs * 1000) setTimeout(tick, 40); else resolve(ts);
  };
  const frame = () => {
    ts.push(performance.now());
    if (performance.now() - t0 < secs * 1000) requestAnimationFrame(frame);
  };
  requestAnimationFrame(frame);
  tick();
})
"""


def _frame_cost(page, secs: float = 3.0) -> dict[str, float]:
    """Frame interval [ms] while the page re-renders its scene continuously."""
    ts = page.evaluate(_FRAME_COST_JS, secs)
    return _stats(list(np.diff(ts) / 1e3))


@contextlib.contextmanager
def _empty_viser_page(p, viewport: dict[str, int], app_lights: bool = False):
    """A page of an empty viser scene in our page setup (our page script: no MSAA on
    software WebGL; z up; ``app_lights``: default lights without shadows, as our app)."""
    import viser

    from server.bridge import _JS_FILE
    from server.headless import launch_context

    with contextlib.redirect_stdout(io.StringIO()):  # viser's banner: not into our JSON
        server = viser.ViserServer(host="127.0.0.1", port=_free_port(), verbose=False)
    try:
        server.scene.set_up_direction("+z")
        if app_lights:
            server.scene.configure_default_lights(cast_shadow=False)
        ctx = launch_context(p, viewport)
        try:
            ctx.add_init_script(path=str(_JS_FILE))
            page = ctx.new_page()
            page.goto(f"http://127.0.0.1:{server.get_port()}/")
            page.wait_for_selector("canvas[data-engine]", timeout=60_000)
            page.get_by_text("Connected").first.wait_for(timeout=60_000)
            page.wait_for_timeout(1500)
            yield page
        finally:
            ctx.close()
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()


def _empty_scene_frame(p, viewport: dict[str, int]) -> dict[str, object]:
    """The frame interval of an empty viser scene (same page setup)."""
    with _empty_viser_page(p, viewport) as page:
        return {"frame_interval_rendering": _frame_cost(page)}


def _app_page(stack: ExitStack, viewport: dict[str, int], init_js: str | None = None):
    """(app, playwright, page): the app with the robot, a Chromium page on it, connected,
    the explorer on double_support at e_z = 0.3 m, the pointer off the canvas."""
    from playwright.sync_api import sync_playwright

    from server.headless import launch_context

    app = App(port=_free_port(), robot=True)
    stack.callback(app.stop)
    p = stack.enter_context(sync_playwright())
    ctx = launch_context(p, viewport)
    stack.callback(ctx.close)
    if init_js is not None:
        ctx.add_init_script(init_js)
    page = ctx.new_page()
    page.goto(app.url)
    page.wait_for_selector("canvas[data-engine]", timeout=60_000)
    page.get_by_text("Connected").first.wait_for(timeout=60_000)
    t_end = time.monotonic() + 60
    while not app.sessions and time.monotonic() < t_end:
        time.sleep(0.05)
    page.mouse.move(990, 610)  # off the canvas: no hover read-out
    app.select_scenario("double_support")
    app.wait_idle(app.set_overrides(Overrides(e_z=0.3)), timeout=30)
    return app, p, page


#: Per-layer render cost in the page (--render-breakdown). The renderer is caught with
#: ``scene.onBeforeRender`` (three.js passes it); then, synchronously, for each variant
#: (everything, each layer hidden in turn, all of ours hidden) ``reps`` times
#: ``renderer.render(scene, camera)`` followed by a 1-pixel ``readPixels`` (which waits
#: until the GPU process, software WebGL here, has drawn the frame): the wall time of
#: one full draw of the scene. Layers are hidden in three.js only (``visible`` of the
#: node's object), nothing is sent to the server. Per layer it also counts what the
#: scene holds: draw calls (renderer.info), meshes / lines, triangles (line segments:
#: 2 triangles each), transparent and double-sided objects, material types.
_RENDER_BREAKDOWN_JS = (
    """
async ([layers, reps, rounds, swaps]) => {
"""
    + RENDERER_JS
    + """  const objs = (prefixes) => {
    const out = [];
    for (const [name, o] of Object.entries(m.nodeRefFromName)) {
      if (o && prefixes.some(([p, exact]) => exact ? name === p : name === p || name.startsWith(p + "/"))) out.push(o);
    }
    return out;
  };
  const shown = (o) => { for (let q = o; q; q = q.parent) if (!q.visible) return false; return true; };
  const count = (roots) => {
    const c = { objects: 0, triangles: 0, transparent: 0, double_sided: 0, materials: {} };
    const seen = new Set();
    for (const r of roots) r.traverse((o) => {
      if (seen.has(o) || !(o.isMesh || o.isLine || o.isPoints) || !shown(o)) return;
      seen.add(o);
      const g = o.geometry, mats = Array.isArray(o.material) ? o.material : [o.material];
      c.objects += 1;
      if (g && g.attributes.instanceStart) c.triangles += 2 * g.attributes.instanceStart.count;
      else if (g && g.index) c.triangles += g.index.count / 3;
      else if (g && g.attributes.position) c.triangles += g.attributes.position.count / 3;
      if (mats.some((x) => x && x.transparent)) c.transparent += 1;
      if (mats.some((x) => x && x.side === 2)) c.double_sided += 1;
      for (const x of mats) if (x) c.materials[x.type] = (c.materials[x.type] || 0) + 1;
    });
    c.triangles = Math.round(c.triangles);
    return c;
  };
  const time = (n) => {
    const ts = [];
    for (let i = 0; i < n; i++) {
      const t0 = performance.now();
      renderer.render(scene, camera);
      gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
      ts.push(performance.now() - t0);
    }
    return med(ts);
  };
  const med = (xs) => { const a = [...xs].sort((p, q) => p - q); return a[Math.floor(a.length / 2)]; };
  time(5);
  // Pairs (everything, the layer hidden) of `reps` draws each, `rounds` times, interleaved:
  // drift from other processes' load hits both halves of a pair alike.
  const out = { canvas_px: [gl.drawingBufferWidth, gl.drawingBufferHeight], pixel_ratio: renderer.getPixelRatio(), layers: {} };
  const all = [];
  out.all_counts = count([scene]);
  time(1);
  out.calls = renderer.info.render.calls;
  for (const [name, prefixes] of layers) {
    const os = objs(prefixes).filter((o) => o.visible);
    const counts = count(os);
    const withAll = [], without = [], saves = [];
    for (let k = 0; k < rounds; k++) {
      const a = time(reps);
      for (const o of os) o.visible = false;
      time(1);
      const w = time(reps);
      for (const o of os) o.visible = true;
      time(1);
      withAll.push(a); without.push(w); saves.push(a - w); all.push(a);
    }
    out.layers[name] = { nodes: os.length, ...counts, with_ms: med(withAll), without_ms: med(without), saves_ms: med(saves) };
  }
  out.all_ms = med(all);
  // The flat surfaces with the standard material of their former colour instead of toon3
  // (server/flat_material.py): pairs (as drawn, standard), interleaved the same way.
  let Std = null;
  scene.traverse((o) => {
    if (o.isMesh && o.material.type === "MeshStandardMaterial") Std = o.material.constructor;
  });
  const meshes = [];
  for (const [name, rgb] of swaps || []) {
    const node = m.nodeRefFromName[name];
    if (!node || Std === null) continue;
    node.traverse((o) => {
      if (!o.isMesh) return;
      const own = o.material;
      const std = new Std({ color: (rgb[0] << 16) | (rgb[1] << 8) | rgb[2], side: own.side,
        transparent: own.transparent, opacity: own.opacity, flatShading: own.flatShading });
      meshes.push([o, own, std]);
    });
  }
  if (meshes.length) {
    const asIs = [], asStd = [], diff = [];
    for (let k = 0; k < rounds; k++) {
      const a = time(reps);
      for (const [o, , std] of meshes) o.material = std;
      time(1);
      const w = time(reps);
      for (const [o, own] of meshes) o.material = own;
      time(1);
      asIs.push(a); asStd.push(w); diff.push(w - a);
    }
    for (const [, , std] of meshes) std.dispose();
    out.standard_swap = { meshes: meshes.length, as_drawn_ms: med(asIs), standard_ms: med(asStd), standard_costs_ms: med(diff) };
  }
  m.requestRender();
  return out;
}
"""
)

#: The layers of --render-breakdown: label -> [(scene node name, exact?)] (prefix: the
#: node and its subtree). "sets (loops)" is every /ecmp/sets line node (not the fill).
_BREAKDOWN_LAYERS: list[tuple[str, list[tuple[str, bool]]]] = [
    ("floor grid", [("/floor", False)]),
    ("robot", [("/robot", False)]),
    ("contacts", [("/ecmp/contacts", False)]),
    (
        "sets (loops)",
        [(f"/ecmp/sets/{k}", True) for k in (*SET_NAMES, "convergence")],
    ),
    ("recovering fill", [("/ecmp/sets/recovering_fill", True)]),
    ("section plane", [("/ecmp/section", True)]),
    ("points", [("/ecmp/points", False)]),
    ("everything of ours", [("/floor", False), ("/robot", False), ("/ecmp", False)]),
]


def _breakdown_page(page, reps: int, rounds: int, layers=None, swaps=()) -> dict[str, object]:
    r = page.evaluate(
        _RENDER_BREAKDOWN_JS,
        [_BREAKDOWN_LAYERS if layers is None else layers, reps, rounds, [list(x) for x in swaps]],
    )
    if r is None:
        raise RuntimeError("the page's three.js renderer was not reachable")
    return dict(r)


def render_breakdown(reps: int = 8, rounds: int = 9) -> dict[str, object]:
    """Per-layer render cost of the explorer's default scene in Chromium (see above).

    The app as --browser-latency sets it up (double_support at e_z = 0.3 m, the
    robot shown, the same viewport and page script). Per layer: ``rounds`` pairs of
    (everything drawn, the layer hidden), each the p50 of ``reps`` synchronous draws;
    the layer's cost is the median over the pairs of the difference. Baseline in the
    same process: an empty viser scene (same page setup, same lights) timed the same
    way; every ms is also given as a ratio over that empty scene's draw.
    """
    viewport = {"width": 1000, "height": 620}
    load0 = os.getloadavg()[0]
    with ExitStack() as stack:
        app, p, page = _app_page(stack, viewport)
        page.wait_for_timeout(2000)
        ours = _breakdown_page(page, reps, rounds, swaps=_swaps())
        empty = _empty_scene_draw(p, viewport, reps, rounds)
    e = float(empty)
    full = float(ours["all_ms"])  # type: ignore[arg-type]
    layers = {}
    for name, lay in ours["layers"].items():  # type: ignore[attr-defined]
        layers[name] = {
            "saves_ms": round(float(lay["saves_ms"]), 2),
            "saves_over_empty_scene": round(float(lay["saves_ms"]) / e, 2),
            **{k: v for k, v in lay.items() if k not in ("saves_ms", "with_ms", "without_ms")},
            "with_ms": round(float(lay["with_ms"]), 2),
            "without_ms": round(float(lay["without_ms"]), 2),
        }
    return {
        "what": "one synchronous draw of the scene (renderer.render + 1-px readPixels) in"
        " Chromium headless, software WebGL; per layer the median over"
        f" {rounds} interleaved pairs (all drawn, layer hidden) of p50s of {reps} draws",
        "scene": "explorer, double_support, e_z = 0.3 m, robot shown, default camera",
        "canvas_px": ours["canvas_px"],
        "pixel_ratio": ours["pixel_ratio"],
        "draw_ms_our_scene": round(full, 2),
        "draw_ms_empty_viser_scene (baseline)": round(e, 2),
        "our_scene_over_empty": round(full / e, 2),
        "draw_calls_our_scene": ours["calls"],
        "counts_our_scene": ours["all_counts"],
        "layers": layers,
        **_swap_report(ours.get("standard_swap"), e),
        "load_average_1min": [round(load0, 2), round(os.getloadavg()[0], 2)],
    }


def _swaps() -> list[tuple[str, list[int]]]:
    """The flat-material nodes and their former standard colours (none before that change)."""
    try:
        from server.flat_material import PROBE_NODES
    except ImportError:
        return []
    return [(n, list(c)) for n, c in PROBE_NODES] + [
        ("/ecmp/contacts/right_foot/sole", [175, 175, 170])
    ]


def _swap_report(sw: object, empty_ms: float) -> dict[str, object]:
    if not isinstance(sw, dict):
        return {}
    return {
        "flat_surfaces_standard_instead_of_toon3": {
            "meshes": sw["meshes"],
            "draw_ms_as_drawn": round(float(sw["as_drawn_ms"]), 2),
            "draw_ms_with_standard": round(float(sw["standard_ms"]), 2),
            "standard_costs_ms": round(float(sw["standard_costs_ms"]), 2),
            "standard_costs_over_empty_scene": round(float(sw["standard_costs_ms"]) / empty_ms, 2),
        }
    }


def _empty_scene_draw(p, viewport: dict[str, int], reps: int, rounds: int) -> float:
    """The draw time [ms] of an empty viser scene (same page setup and lights)."""
    with _empty_viser_page(p, viewport, app_lights=True) as page:
        r = _breakdown_page(page, reps, rounds, [("nothing", [("/none", True)])])
        return float(r["all_ms"])  # type: ignore[arg-type]


def toon_colors() -> dict[str, object]:
    """The toon3 colours that render like the standard material (server/flat_material.py).

    The explorer's double_support scene at e_z = 0.3 m, default camera and top-down;
    per node of :data:`server.flat_material.PROBE_NODES`: the standard pixel, the
    pixel of the colour in the code and the fitted colour (``PROBE_JS``).
    """
    from server.flat_material import PROBE_JS, PROBE_NODES

    out: dict[str, object] = {}
    with ExitStack() as stack:
        app, p, page = _app_page(stack, {"width": 1000, "height": 620})
        for cam in ("default", "top-down"):
            page.get_by_role("button", name=cam, exact=True).click()
            page.wait_for_timeout(2000)
            out[cam] = page.evaluate(PROBE_JS, [[n, list(c)] for n, c in PROBE_NODES])
    return out


def browser_latency(trials: int) -> dict[str, object]:
    """Input-to-canvas latency in Chromium for a slider change and a frame step (see above)."""
    from playwright.sync_api import sync_playwright

    from server.headless import launch_context

    with ExitStack() as stack:
        app = App(port=_free_port(), robot=True)
        stack.callback(app.stop)
        p = stack.enter_context(sync_playwright())
        ctx = launch_context(p, {"width": 1000, "height": 620})
        stack.callback(ctx.close)
        ctx.add_init_script(_LATENCY_JS)
        page = ctx.new_page()
        page.goto(app.url)
        page.wait_for_selector("canvas[data-engine]", timeout=60_000)
        page.get_by_text("Connected").first.wait_for(timeout=60_000)
        page.add_style_tag(content=".mantine-Notifications-root{display:none !important}")
        t_end = time.monotonic() + 60
        while not app.sessions and time.monotonic() < t_end:
            time.sleep(0.05)
        page.mouse.move(990, 610)  # off the canvas: no hover read-out
        stamps = _Stamps(app.default)
        app.select_scenario("double_support")
        app.wait_idle(app.set_overrides(Overrides(e_z=0.3)), timeout=30)
        page.wait_for_timeout(1500)
        page.wait_for_timeout(2000)
        rec = page.evaluate("window.__frames.slice(-120)")
        gaps = list(np.diff(rec) / 1e3)  # the page's frame intervals while idle
        canvas_js = (
            "(() => { const c = document.querySelector('canvas[data-engine]');"
            " return [c.width, c.height]; })()"
        )
        canvas = {"slider": page.evaluate(canvas_js)}
        e0 = 0.3
        thumb = page.locator('[role=slider][aria-valuemin="-0.5"][aria-valuemax="0.3"]').first
        thumb.focus()
        slider = _latency_trials(
            page,
            lambda: page.keyboard.press("ArrowLeft"),
            lambda k: f"e_z = {e0 - 0.01 * (k + 1):+.3f} m",  # the Numbers panel's line
            trials,
            stamps,
        )
        e_z_end = app.current.frame.e_z if app.current is not None else float("nan")
        session = app.play_sweep()
        session.clock.playing = False
        for i in range(len(session.frames)):
            session.cache.get(i)  # prefetched: playback of cached sets
        session.clock.seek_index(0)
        app.wait_idle(app.request_redraw(), timeout=30)
        page.evaluate("document.activeElement && document.activeElement.blur()")
        n = min(trials, len(session.frames) - 1)
        total = len(session.frames)
        step = _latency_trials(
            page,
            lambda: page.keyboard.press("ArrowRight"),
            lambda k: frame_label(k + 1, total) + " ·",  # the status line after the step
            n,
            stamps,
        )
        steps_done = session.clock.index
        scene_frame = _frame_cost(page)
        renderer = page.evaluate("window.__ecmpSoftwareGL")
        canvas["frame_step"] = page.evaluate(canvas_js)
        empty = _empty_scene_frame(p, {"width": 1000, "height": 620})
    f = _stats(gaps)
    out: dict[str, object] = {
        "what": "keydown in the page -> first animation frame after the redraw it caused"
        " reached the page (Chromium, headless, software WebGL)",
        "slider_e_z_keydown_to_frame": slider,
        "slider_final_e_z": round(e_z_end, 3),
        "frame_step_key_to_frame": step,
        "frame_steps_reached": steps_done,
        "baseline_idle_frame_interval": f,
        "software_webgl": renderer,
        "canvas_px": canvas,
        "frame_interval_rendering_our_scene": scene_frame,
        "frame_interval_rendering_empty_viser_scene": empty["frame_interval_rendering"],
        "load_average_1min": round(os.getloadavg()[0], 2),
        "goal_p95_ms": 100.0,
    }
    for k in ("slider_e_z_keydown_to_frame", "frame_step_key_to_frame"):
        r = out[k]
        if isinstance(r, dict) and "p95_ms" in r:
            out[k.replace("_to_frame", "_p95_over_frame_interval_p95")] = round(
                float(r["p95_ms"]) / max(f["p95_ms"], 1e-9), 2
            )
    out["meets_goal"] = all(
        float(r.get("p95_ms", 1e9)) <= 100.0  # type: ignore[arg-type]
        for r in (slider, step)
    )
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=2, help="passes over the frames")
    ap.add_argument("--slider", type=int, default=80, help="slider changes to time")
    ap.add_argument("--browser", action="store_true", help="connect a headless Chromium")
    ap.add_argument("--log", default=None, help="play this MCAP log instead of the e_z sweeps")
    ap.add_argument("--live", type=float, default=0.0, help="measure the live session [s]")
    ap.add_argument("--long-log", default=None, help="a long log, or e.g. 10min to write one")
    ap.add_argument("--seeks", type=int, default=100, help="random seeks in --long-log")
    ap.add_argument(
        "--old-path", action="store_true", help="--long-log: also time the eager load it replaces"
    )
    ap.add_argument(
        "--browser-latency",
        type=int,
        default=0,
        metavar="N",
        help="measure input-to-canvas latency in Chromium, N trials each (>= 30)",
    )
    ap.add_argument(
        "--render-breakdown",
        action="store_true",
        help="per-layer draw time of the scene in Chromium against an empty viser scene",
    )
    ap.add_argument(
        "--toon-colors",
        action="store_true",
        help="measure server/flat_material.py's toon colours in Chromium",
    )
    args = ap.parse_args(argv)
    if args.long_log or args.browser_latency > 0 or args.render_breakdown or args.toon_colors:
        if args.toon_colors:
            out = toon_colors()
        elif args.render_breakdown:
            out = render_breakdown()
        elif args.long_log:
            out = long_log(args.long_log, args.seeks, args.old_path)
        else:
            out = browser_latency(args.browser_latency)
        json.dump(out, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    if args.live > 0:
        with ExitStack() as stack:
            app = App(port=_free_port(), robot=True)
            stack.callback(app.stop)
            app.wait_idle(timeout=30)
            if args.browser:
                _connect_browser(stack, app.url)
            runs = [_live(app, args.live, process) for process in (True, False)]
        out_live = {
            "browser_connected": bool(args.browser),
            "live": runs,
            "target": {"rtf": 1.0},
            "meets_target": any(float(r["rtf"]) >= 0.99 for r in runs),  # type: ignore[arg-type]
        }
        json.dump(out_live, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0

    rng = random.Random(0)
    with ExitStack() as stack:
        app = App(port=_free_port(), robot=True)
        stack.callback(app.stop)
        app.wait_idle(timeout=30)
        if args.browser:
            _connect_browser(stack, app.url)
        if args.log:
            from server.sources import frames_from_log

            frames = frames_from_log(args.log).frames
        else:
            swept = [f for s in app.scenarios.values() for f in sweep_frames(s)]
            # One time axis over the concatenation.
            frames = [dataclasses.replace(f, t_s=k * 0.1) for k, f in enumerate(swept)]
        order = [i for _ in range(args.repeat) for i in rng.sample(range(len(frames)), len(frames))]

        # Cached playback.
        session = app.load_playback(frames, "bench", prefetch=False)
        for i in range(len(frames)):
            session.cache.get(i)
        cached = _time_frames(app, order)

        # Baseline: recompute at every frame change.
        session = app.load_playback(frames, "bench-baseline", prefetch=False)
        session.cache = _NoCache(session.frames)
        baseline = _time_frames(app, order)

        # Slider: unseen e_z values on the explorer's scenarios.
        app.close_playback()
        slider, bare = [], []
        names = list(app.scenarios)
        for k in range(args.slider):
            name = names[k % len(names)]
            if app.current is None or app.current.name != name:
                app.wait_idle(app.select_scenario(name))
            e_z = round(rng.uniform(-0.5, 0.3), 6)
            t0 = time.perf_counter()
            app.wait_idle(app.set_overrides(Overrides(e_z=e_z)), timeout=30)
            slider.append(time.perf_counter() - t0)
            if app.current.frame.e_z != e_z:
                raise RuntimeError("slider value not drawn")
            sc = app.scenarios[name]
            f = apply_overrides(sc.frame, Overrides(e_z=e_z))
            t0 = time.perf_counter()
            compute_sets(f, constraints=sc.constraints)
            bare.append(time.perf_counter() - t0)

    c, b, s, r = _stats(cached), _stats(baseline), _stats(slider), _stats(bare)
    out = {
        "sequence": args.log or "e_z sweeps of the bundled scenarios",
        "frames": len(frames),
        "browser_connected": bool(args.browser),
        "playback_cached": c,
        "playback_recompute_baseline": b,
        "playback_speedup_p95": round(b["p95_ms"] / c["p95_ms"], 2),
        "slider_to_updated_sets": s,
        "compute_sets_only": r,
        "slider_overhead_ratio_p95": round(s["p95_ms"] / r["p95_ms"], 2),
        "targets": {"frame_change_p95_ms": 30.0, "slider_p95_ms": 100.0},
        "meets_targets": c["p95_ms"] <= 30.0 and s["p95_ms"] <= 100.0,
    }
    json.dump(out, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
