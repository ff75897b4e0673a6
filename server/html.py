"""One escaping helper for every string from a file that reaches the GUI's HTML or Markdown.

Contact names, phases, paths and model names come from logs the viewer did not
write. viser renders ``add_html`` as HTML and ``add_markdown`` as Markdown
(which passes inline HTML through), so such strings go through :func:`esc`
before they are put into either.
"""

from __future__ import annotations

import html

#: Markdown characters that would turn a name into emphasis, code, a link or a table cell.
_MD = str.maketrans({c: f"\\{c}" for c in "\\`*_[]()#|~"})


def esc(value: object) -> str:
    """``value`` as text safe inside HTML (``add_html``), attribute values included."""
    return html.escape(str(value), quote=True)


def esc_md(value: object) -> str:
    """``value`` as literal text inside Markdown (``add_markdown``).

    Markdown punctuation is backslash-escaped first (so ``left_foot`` shows as
    typed, not as emphasis), then HTML special characters become entities
    (viser's Markdown passes inline HTML through).
    """
    return html.escape(str(value).translate(_MD), quote=True)
