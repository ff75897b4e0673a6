"""Files the viewer serves from its own origin: the page (titled "ecmp-viz") and published reports.

viser 1.1.1 has no option for the page title: its client's ``index.html``
says ``<title>Viser</title>``. :meth:`PublishedFiles.route` answers ``/`` and
``/index.html`` with that file, the title replaced. It also serves the files
the app published (:meth:`PublishedFiles.publish`, e.g. the report of
"analyse recording") under ``/ecmp-files/<n>/<name>``: ``n`` names a
published folder, ``name`` a plain file in it (no ``/``, no ``..``); every
other path goes to viser. The guard (:mod:`server.guard`) checks Host,
Origin and token before any of this runs.
"""

from __future__ import annotations

import mimetypes
import re
import threading
from pathlib import Path
from urllib.parse import quote, unquote

import viser

TITLE = "ecmp-viz"
PREFIX = "/ecmp-files/"
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
_TYPES = {".html": "text/html; charset=utf-8", ".json": "application/json", ".png": "image/png"}


def titled_index() -> bytes:
    """viser's client page with the title ``ecmp-viz``."""
    html = (Path(viser.__file__).parent / "client" / "build" / "index.html").read_text()
    return html.replace("<title>Viser</title>", f"<title>{TITLE}</title>", 1).encode()


class PublishedFiles:
    """The page and the published folders (thread-safe)."""

    def __init__(self) -> None:
        self._dirs: list[Path] = []
        self._lock = threading.Lock()
        self._index: bytes | None = None

    def publish(self, path: Path) -> str:
        """Serve ``path`` and its sibling files; returns the URL path of ``path`` (quoted)."""
        path = Path(path).resolve()
        with self._lock:
            if path.parent in self._dirs:
                n = self._dirs.index(path.parent)
            else:
                self._dirs.append(path.parent)
                n = len(self._dirs) - 1
        return f"{PREFIX}{n}/{quote(path.name)}"

    def lookup(self, url_path: str) -> Path | None:
        """The published file of ``url_path`` (None: not one)."""
        if not url_path.startswith(PREFIX):
            return None
        rest = url_path[len(PREFIX) :].split("/")
        if len(rest) != 2 or not rest[0].isdigit():
            return None
        name = unquote(rest[1])
        if not _NAME.match(name) or ".." in name:
            return None
        with self._lock:
            n = int(rest[0])
            if n >= len(self._dirs):
                return None
            f = self._dirs[n] / name
        return f if f.is_file() else None

    def route(self, url_path: str) -> tuple[bytes, str] | None:
        """(body, content type) for a path this module answers, else None (viser's)."""
        path = url_path.partition("?")[0]
        if path in ("/", "/index.html"):
            if self._index is None:
                self._index = titled_index()
            return self._index, "text/html; charset=utf-8"
        f = self.lookup(path)
        if f is None:
            return None
        ctype = _TYPES.get(f.suffix.lower()) or (
            mimetypes.guess_type(f.name)[0] or "application/octet-stream"
        )
        return f.read_bytes(), ctype
