"""Screenshot export: the browser renders the scene (viser's ``client.get_render``), we save a PNG.

The PNG goes into the app's output folder and is offered to the browser
as a download. The encoder is a few lines of zlib (no imaging dependency).

Waiting for a browser's render must not hold viser's callback threads (32,
shared by every tab): :class:`ScreenshotQueue` waits in a thread of its own,
allows one pending render per tab and :data:`MAX_PENDING` in all, and gives
up after :data:`RENDER_TIMEOUT_S`, so a tab that never answers costs one
thread for a few seconds and blocks nobody else.
"""

from __future__ import annotations

import struct
import threading
import time
import zlib
from collections.abc import Callable
from concurrent.futures import Future
from pathlib import Path

import numpy as np
import viser

#: Default render height [px]; the width follows the client's camera aspect.
RENDER_HEIGHT = 900
#: How long a tab may take to render a screenshot [s].
RENDER_TIMEOUT_S = 10.0
#: Renders pending at once over all tabs.
MAX_PENDING = 4


def png_bytes(image: np.ndarray) -> bytes:
    """Encode an (H, W, 3) or (H, W, 4) uint8 image as PNG (8-bit RGB / RGBA)."""
    img = np.ascontiguousarray(image, dtype=np.uint8)
    if img.ndim != 3 or img.shape[2] not in (3, 4):
        raise ValueError(f"expected an (H, W, 3|4) image, got shape {img.shape}")
    h, w, c = img.shape
    raw = b"".join(b"\x00" + img[y].tobytes() for y in range(h))

    def chunk(tag: bytes, data: bytes) -> bytes:
        body = tag + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    ihdr = struct.pack(">IIBBBBB", w, h, 8, 6 if c == 4 else 2, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", ihdr)
        + chunk(b"IDAT", zlib.compress(raw, 6))
        + chunk(b"IEND", b"")
    )


def save_screenshot(
    client: viser.ClientHandle,
    out_dir: Path,
    height: int = RENDER_HEIGHT,
    download: bool = True,
    timeout: float = 30.0,
    compose: Callable[[np.ndarray], np.ndarray] | None = None,
) -> Path:
    """Render the client's view, save it as ``out_dir/ecmp-viz-<time>.png``, offer a download.

    Args:
        client: the browser tab whose camera is rendered.
        out_dir: output folder (created).
        height: image height [px]; the width keeps the camera's aspect ratio.
        download: also send the file to the browser.
        timeout: how long to wait for the browser's render [s].
        compose: turns the render into the saved picture (e.g. the legend and the
            plots beside it, :func:`server.video.compose_snapshot`); None: as rendered.
    """
    aspect = float(getattr(client.camera, "aspect", 16 / 9) or 16 / 9)
    width = max(16, int(round(height * aspect)))
    img = client.get_render(height=height, width=width, transport_format="png", timeout=timeout)
    data = png_bytes(img if compose is None else compose(img))
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"ecmp-viz-{time.strftime('%Y%m%d-%H%M%S')}-{client.client_id}.png"
    path.write_bytes(data)
    if download:
        client.send_file_download(path.name, data, save_immediately=True)
    return path


class ScreenshotQueue:
    """Screenshots rendered off viser's threads: one pending per tab, a few in all.

    Args:
        out_dir: where the PNGs go.
        on_done: called (in the render's thread) with the client, the file
            (None on failure) and an error message ("" on success).
        timeout: how long one render may take [s].
        max_pending: renders pending at once over all tabs.
    """

    def __init__(
        self,
        out_dir: Path,
        on_done: Callable[[viser.ClientHandle, Path | None, str], None] | None = None,
        timeout: float = RENDER_TIMEOUT_S,
        max_pending: int = MAX_PENDING,
    ) -> None:
        self.out_dir = out_dir
        self._on_done = on_done
        self.timeout = timeout
        self.max_pending = max_pending
        self._lock = threading.Lock()
        self._pending: set[int] = set()

    @property
    def pending(self) -> frozenset[int]:
        """Client ids with a render in flight."""
        with self._lock:
            return frozenset(self._pending)

    def request(
        self,
        client: viser.ClientHandle,
        compose: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> Future[Path] | None:
        """Start a screenshot of ``client``'s view; None (refused) while one is pending.

        Returns at once; the future holds the file, or the render's error.
        ``compose``: see :func:`save_screenshot`.
        """
        cid = int(client.client_id)
        with self._lock:
            if cid in self._pending or len(self._pending) >= self.max_pending:
                return None
            self._pending.add(cid)
        fut: Future[Path] = Future()
        threading.Thread(
            target=self._run, args=(client, fut, compose), name=f"ecmp-shot-{cid}", daemon=True
        ).start()
        return fut

    def _run(
        self,
        client: viser.ClientHandle,
        fut: Future[Path],
        compose: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> None:
        path: Path | None = None
        error = ""
        try:
            path = save_screenshot(client, self.out_dir, timeout=self.timeout, compose=compose)
        except (TimeoutError, RuntimeError, ValueError, OSError) as exc:
            error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        finally:
            with self._lock:
                self._pending.discard(int(client.client_id))
        if self._on_done is not None:
            self._on_done(client, path, error)
        if path is not None:
            fut.set_result(path)
        else:
            fut.set_exception(RuntimeError(f"screenshot failed: {error}"))
