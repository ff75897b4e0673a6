"""Escaping of strings from files (phases, names, paths, ...) before they reach the browser."""

from __future__ import annotations

import html


def esc(text: object) -> str:
    """``text`` as HTML text, safe in element content and quoted attributes (``&<>"'``)."""
    return html.escape(str(text), quote=True)
