"""Debian's chromium, headless, for the browser tests, the screenshots and the benchmark.

Never ``playwright install``: Playwright drives the system browser at
:data:`CHROMIUM` with the flags this machine needs (no GPU, no background
networking: nothing but 127.0.0.1 is reachable here).
"""

from __future__ import annotations

import shutil
import tempfile
from typing import Any

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)


def launch_context(
    playwright: Any, viewport: dict[str, int], extra_args: tuple[str, ...] = (), **kw: Any
) -> Any:
    """A persistent browser context with a fresh profile folder (removed on close).

    Args:
        playwright: the object of ``sync_playwright()``.
        viewport: ``{"width": w, "height": h}``.
        extra_args: more Chromium flags (e.g. ``--host-resolver-rules=MAP x 127.0.0.1``).
        **kw: more options of ``launch_persistent_context`` (e.g. accept_downloads).
    """
    profile = tempfile.mkdtemp(prefix="ecmp-viz-chromium-")
    ctx = playwright.chromium.launch_persistent_context(
        profile,
        executable_path=CHROMIUM,
        args=[*CHROMIUM_ARGS, *extra_args],
        headless=True,
        viewport=viewport,
        **kw,
    )
    ctx.on("close", lambda *_: shutil.rmtree(profile, ignore_errors=True))
    return ctx
