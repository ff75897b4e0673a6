"""Helpers shared by the server and browser tests (one copy instead of one per file).

Import them as ``from helpers import until, free_port, ...`` (pytest puts tests/ on
``sys.path``, as for ``conftest``). Four groups:

* ports, waits and apps: :func:`free_port`, :func:`until`, :func:`running_app`,
  :func:`first_scenario`, :func:`quiet_viser_server`;
* a real browser (Playwright on Debian's chromium): :func:`require_browser`,
  :func:`browser_context`, :func:`open_page`, :func:`settle`,
  :func:`hide_notifications`, :func:`pick`, :func:`expand`;
* pixels and video: :func:`pixels`, :func:`canvas_shot`, :func:`near`,
  :func:`decode_video`, :func:`shots_dir`;
* a raw websocket tab that speaks viser's protocol without a browser:
  :func:`ws_tab`, :func:`msg`, :func:`send_camera`, :func:`register`.

Playwright, Pillow, PyAV, msgspec, websockets and viser are imported inside the
helpers that need them, so a module that only wants :func:`free_port` imports
none of them (and ``require_browser`` can still skip a module cleanly).
"""

from __future__ import annotations

import contextlib
import importlib
import io
import os
import socket
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType
from typing import Any, TypeVar

import numpy as np
import pytest

T = TypeVar("T")

# --------------------------------------------------------- ports, waits, apps


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (bind to port 0, read it back)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def until(
    cond: Callable[[], T], timeout: float = 30.0, what: str = "condition", every: float = 0.05
) -> T:
    """Poll ``cond`` every ``every`` s until it is truthy; return that value.

    Raises:
        AssertionError: ``timed out after {timeout} s waiting for {what}``.
    """
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        value = cond()
        if value:
            return value
        time.sleep(every)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


@contextlib.contextmanager
def running_app(wait_s: float | None = 60.0, **start_kw: Any) -> Iterator[Any]:
    """``server.app.start(port=free_port(), **start_kw)``, stopped on exit (also on failure).

    Args:
        wait_s: wait this long for the first redraw (asserted); ``None``: do not wait.
        **start_kw: the other arguments of :func:`server.app.start`.
    """
    from server.app import start

    app = start(port=free_port(), **start_kw)
    try:
        if wait_s is not None:
            assert app.wait_idle(timeout=wait_s)
        yield app
    finally:
        app.stop()


def first_scenario() -> dict[str, Any]:
    """The first bundled scenario alone, for an app that should start fast."""
    from server.records import bundled_scenarios

    return dict([next(iter(bundled_scenarios().items()))])


@contextlib.contextmanager
def quiet_viser_server() -> Iterator[Any]:
    """A bare viser server on a free loopback port, its start/stop banners swallowed."""
    import viser

    with contextlib.redirect_stdout(io.StringIO()):
        s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        yield s
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            s.stop()


# ------------------------------------------------------------------ a browser


def require_browser() -> tuple[ModuleType, ModuleType]:
    """(PIL.Image, playwright.sync_api) for a browser test module, or skip the module.

    Under CI (``CI`` set, e.g. ``CI=true``) a missing Playwright, Pillow or Debian
    chromium FAILS (a RuntimeError at collection) instead of skipping: CI must run
    the browser tests. Call at module level.
    """
    from server.headless import CHROMIUM

    ci = bool(os.environ.get("CI"))
    mods = []
    for name in ("PIL.Image", "playwright.sync_api"):
        try:
            mods.append(importlib.import_module(name))
        except ImportError as exc:
            if ci:
                raise RuntimeError(f"{name} is missing: CI must run the browser tests") from exc
            pytest.skip(f"{name} not installed", allow_module_level=True)
    if not os.path.exists(CHROMIUM):
        if ci:
            raise RuntimeError(f"{CHROMIUM} is missing: CI must run the browser tests")
        pytest.skip(f"{CHROMIUM} not installed", allow_module_level=True)
    return mods[0], mods[1]


@contextlib.contextmanager
def browser_context(viewport: dict[str, int], **kw: Any) -> Iterator[Any]:
    """A headless chromium context (:func:`server.headless.launch_context`), closed on exit.

    Args:
        viewport: ``{"width": w, "height": h}``.
        **kw: ``extra_args`` and options of ``launch_persistent_context`` (accept_downloads).
    """
    from playwright.sync_api import sync_playwright

    from server.headless import launch_context

    with sync_playwright() as p:
        ctx = launch_context(p, viewport, **kw)
        try:
            yield ctx
        finally:
            ctx.close()


def open_page(ctx: Any, url: str, timeout_ms: int = 60_000) -> Any:
    """A new page on ``url``, once viser's canvas is there and the page says "Connected"."""
    page = ctx.new_page()
    page.goto(url)
    page.wait_for_selector("canvas", timeout=timeout_ms)
    page.get_by_text("Connected").first.wait_for(timeout=timeout_ms)
    return page


def settle(page: Any, wait_ms: int = 1500) -> None:
    """Close viser's toasts ('software WebGL') and give the renderer a few frames."""
    for b in page.locator(".mantine-Notification-closeButton").all():
        try:
            b.click(timeout=2000)
        except Exception:  # noqa: BLE001 - the toast may close by itself
            pass
    page.wait_for_timeout(wait_ms)


def hide_notifications(page: Any) -> None:
    """Hide viser's toasts for good (a stylesheet), so they never cover the GUI."""
    page.add_style_tag(content=".mantine-Notifications-root{display:none !important}")


def pick(page: Any, label: str, value: str, timeout_ms: int = 10_000) -> None:
    """Choose ``value`` in the dropdown labelled ``label`` (native select or combobox).

    A Mantine combobox is opened and its option clicked; when the open list lies
    partly off-screen (floating-ui placed it outside the viewport, seen twice on a
    loaded machine) Playwright never finds the option on screen within
    ``timeout_ms``, and the click is dispatched to the option itself, the handler a
    user's click reaches.
    """
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    combo = page.get_by_label(label, exact=True)
    if combo.evaluate("e => e.tagName") == "SELECT":
        combo.select_option(value)
        return
    combo.click()
    option = page.get_by_role("option", name=value, exact=True)
    try:
        option.click(timeout=timeout_ms)
    except PlaywrightTimeout:
        option.dispatch_event("click")


def expand(page: Any, folder: str, wait_ms: int = 300) -> None:
    """Open a collapsed GUI folder by its title, then let it unfold for ``wait_ms``."""
    page.get_by_text(folder, exact=True).first.click()
    page.wait_for_timeout(wait_ms)


# ---------------------------------------------------------- pixels and video


def pixels(png: bytes) -> np.ndarray:
    """A PNG as an (h, w, 3) int16 RGB array (int16: differences of images stay signed)."""
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)


def canvas_shot(page: Any, selector: str = "canvas") -> np.ndarray:
    """The first ``selector`` element's screenshot (by default viser's WebGL canvas), int16."""
    return pixels(page.locator(selector).first.screenshot())


def near(img: np.ndarray, rgb: tuple[int, int, int], tol: int = 40) -> np.ndarray:
    """Mask of the pixels whose every channel is within ``tol`` of ``rgb``."""
    return np.all(np.abs(img.astype(np.int16) - np.array(rgb)) <= tol, axis=-1)


def decode_video(path: Path) -> tuple[list[np.ndarray], str, str]:
    """(RGB frames, codec name, pixel format) of a video file, decoded with PyAV."""
    import av

    with av.open(str(path)) as c:
        cc = c.streams.video[0].codec_context
        frames = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
        return frames, cc.name, cc.pix_fmt


def shots_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Where screenshots go: ``ECMP_VIZ_SHOTS`` when set (kept), else a pytest tmp dir."""
    d = os.environ.get("ECMP_VIZ_SHOTS")
    out = Path(d) if d else tmp_path_factory.mktemp("shots")
    out.mkdir(parents=True, exist_ok=True)
    return out


# ------------------------------------------------------------ a raw websocket tab

#: A camera message's fields: what a browser tab sends first, which makes it a client.
CAMERA = dict(
    wxyz=(1.0, 0.0, 0.0, 0.0), position=(2.0, -2.0, 1.5), fov=0.75, near=0.01, far=100.0,
    image_height=600, image_width=900, look_at=(0.0, 0.0, 0.7), up_direction=(0.0, 0.0, 1.0),
)  # fmt: skip


def msg(type_: str, **fields: Any) -> bytes:
    """One viser message (msgpack of ``{"type": type_, **fields}``)."""
    import msgspec

    return msgspec.msgpack.encode({"type": type_, **fields})


def ws_tab(app: Any, open_timeout: float = 10.0) -> Any:
    """A websocket to the app's viser server from its own origin, as a tab opens it.

    Use it as a context manager; it renders nothing and answers no render request.
    """
    import viser
    from websockets.sync.client import connect

    port = app.server.get_port()
    return connect(
        f"ws://127.0.0.1:{port}",
        origin=f"http://127.0.0.1:{port}",  # type: ignore[arg-type]
        subprotocols=[f"viser-v{viser.__version__}"],  # type: ignore[list-item]
        max_size=None,
        open_timeout=open_timeout,
    )


def send_camera(ws: Any) -> None:
    """Send :data:`CAMERA`, which makes the connection one of viser's clients."""
    ws.send(msg("ViewerCameraMessage", **CAMERA))


def register(ws: Any, app: Any, timeout: float = 30.0) -> None:
    """Send a camera and wait until the tab is a client of viser's AND has its app session.

    viser lists the client first; the app's connect callback builds the tab's
    session after that, and a test that acts before it would reach another session.

    Raises:
        AssertionError: neither showed up within ``timeout`` s.
    """
    send_camera(ws)
    until(
        lambda: app.server.get_clients() and app.sessions,
        timeout,
        "the raw tab as a client with its session",
    )
