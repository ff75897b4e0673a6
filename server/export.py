"""Screenshot export: the browser renders the scene (viser's ``client.get_render``), we save a PNG.

The PNG goes into the app's output folder and is offered to the browser
as a download. The encoder is a few lines of zlib (no imaging dependency).
"""

from __future__ import annotations

import struct
import time
import zlib
from pathlib import Path

import numpy as np
import viser

#: Default render height [px]; the width follows the client's camera aspect.
RENDER_HEIGHT = 900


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
) -> Path:
    """Render the client's view, save it as ``out_dir/ecmp-viz-<time>.png``, offer a download.

    Args:
        client: the browser tab whose camera is rendered.
        out_dir: output folder (created).
        height: image height [px]; the width keeps the camera's aspect ratio.
        download: also send the file to the browser.
        timeout: how long to wait for the browser's render [s].
    """
    aspect = float(getattr(client.camera, "aspect", 16 / 9) or 16 / 9)
    width = max(16, int(round(height * aspect)))
    img = client.get_render(height=height, width=width, transport_format="png", timeout=timeout)
    data = png_bytes(img)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"ecmp-viz-{time.strftime('%Y%m%d-%H%M%S')}-{client.client_id}.png"
    path.write_bytes(data)
    if download:
        client.send_file_download(path.name, data, save_immediately=True)
    return path
