"""Strings from files as literal text inside viser's Markdown (which renders raw HTML).

viser's Markdown component parses raw HTML without sanitising it, so a log's
string must be HTML-escaped; Markdown punctuation is backslash-escaped so a
name cannot turn into a link, an image or a heading either.
"""

from __future__ import annotations

import re

from server.html import esc

_MD_PUNCT = re.compile(r"([\\`*_{}\[\]()#+\-.!|~])")


def md_text(text: object) -> str:
    """``text`` as literal Markdown text: HTML-escaped, Markdown syntax escaped, one line."""
    one_line = " ".join(str(text).split())
    return esc(_MD_PUNCT.sub(r"\\\1", one_line))
