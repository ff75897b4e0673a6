"""Video export benchmark: seconds per exported frame, against the browser's bare render.

One app on a free loopback port, one headless Chromium tab (/usr/bin/chromium)
playing a demo log. In the same process and at the same render size:

* **baseline, bare render**: ``client.get_render`` of the unchanged scene,
  N times (what any browser-rendered frame costs at least);
* **export**: :func:`server.video.export_video` of N frames (seek, redraw,
  render in the browser, the legend/plots panel, H.264 encoding);
* **panel** and **encode**: the compositor's and PyAV's share, timed alone on
  the same frames (no browser).

Prints the per-frame times and the ratio export / bare render. Software
WebGL (no GPU) on a shared machine: the absolute numbers follow the load.

Run: ``python benchmarks/video_export.py [--frames 10] [--height 360] [--log PATH]``
"""

from __future__ import annotations

import argparse
import socket
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from server.app import start  # noqa: E402
from server.compose import compose, panel_width  # noqa: E402
from server.headless import launch_context  # noqa: E402
from server.video import _Mp4, export_video, playback_header, playback_overlay  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--height", type=int, default=360)
    ap.add_argument("--fps", type=float, default=10.0)
    ap.add_argument("--log", default="balance-push.mcap", help="a file of assets/demo")
    args = ap.parse_args()
    from playwright import sync_api

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = int(s.getsockname()[1])
    out = Path(tempfile.mkdtemp(prefix="ecmp-video-bench-"))
    app = start(port=port, out_dir=out)
    try:
        with sync_api.sync_playwright() as p:
            ctx = launch_context(p, {"width": 1000, "height": 620})
            page = ctx.new_page()
            page.goto(app.url)
            page.get_by_text("Connected").first.wait_for(timeout=60_000)
            while not app.sessions:
                time.sleep(0.05)
            tab = app.session_of(max(app.sessions))
            tab.open_log(args.log)
            tab.wait_idle(timeout=60)
            client = tab.server
            from server.video import render_size

            h, w = render_size(client, args.height)  # type: ignore[arg-type]
            client.get_render(height=h, width=w, transport_format="jpeg", timeout=120)  # warm
            t0 = time.perf_counter()
            views = [
                client.get_render(height=h, width=w, transport_format="jpeg", timeout=120)  # type: ignore[union-attr]
                for _ in range(args.frames)
            ]
            bare = (time.perf_counter() - t0) / args.frames
            t_start = 1.0
            r = export_video(tab, t_start, t_start + args.frames / args.fps, args.fps, height=h)
            exp = r.seconds_per_frame
            session = tab.session
            assert session is not None
            ov = playback_overlay(session, panel_width(h), h, None)
            t0 = time.perf_counter()
            frames = [
                compose(views[k], ov.render(session.frames[k].t_s, playback_header(session, k)))
                for k in range(args.frames)
            ]
            panel = (time.perf_counter() - t0) / args.frames
            mp4 = _Mp4(out / "enc.mp4", args.fps, frames[0].shape[1], frames[0].shape[0])
            t0 = time.perf_counter()
            for f in frames:
                mp4.write(np.asarray(f))
            mp4.close()
            enc = (time.perf_counter() - t0) / args.frames
            ctx.close()
    finally:
        app.stop()
    print(f"{args.frames} frames, view {w}x{h}, video {r.width}x{r.height}, {args.log}")
    print(f"baseline, bare browser render: {bare * 1e3:8.1f} ms/frame")
    print(f"export (everything)          : {exp * 1e3:8.1f} ms/frame")
    print(f"  of which panel (matplotlib): {panel * 1e3:8.1f} ms/frame")
    print(f"  of which encode (PyAV x264): {enc * 1e3:8.1f} ms/frame")
    print(f"ratio export / bare render   : {exp / bare:8.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
