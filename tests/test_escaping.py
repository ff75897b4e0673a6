"""Strings from files never become markup: viewer HTML/Markdown, report.html, batch index.html.

Each output is parsed by an independent parser (the standard library's
``html.parser``, ``markdown-it`` for Markdown with raw HTML enabled, as viser
renders it) and must contain no element the hostile string tried to create,
while the string itself comes back as text.
"""

from __future__ import annotations

from html.parser import HTMLParser

import pytest

HOSTILE = [
    "<img src=x onerror=window.__pwned=1>",
    '"><script>window.__pwned=1</script>',
    "' onmouseover='window.__pwned=1",
    "[click](javascript:alert(1)) ![i](http://127.0.0.1:9/x.png) **bold** `code` # head",
    "</div><svg onload=alert(1)>",
]
#: Elements our own markup uses; anything else in the output was injected.
OWN_TAGS = {
    "div", "span", "p", "b", "h1", "h2", "table", "tr", "th", "td", "svg", "rect", "text",
    "title", "polyline", "polygon", "circle", "line", "details", "summary", "pre", "html",
    "head", "meta", "style", "body", "figure", "figcaption", "a", "strong", "em", "ul", "li",
    "g", "path", "defs", "use", "clippath",  # matplotlib's SVG (the report's plots)
}  # fmt: skip


class _Collect(HTMLParser):
    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.tags: list[str] = []
        self.attrs: list[tuple[str, str | None]] = []
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        self.attrs.extend(attrs)

    def handle_data(self, data):
        self.text.append(data)


def _parse(markup: str) -> _Collect:
    p = _Collect()
    p.feed(markup)
    p.close()
    return p


def _assert_inert(markup: str, hostile: str, *, as_attr: bool = False) -> None:
    p = _parse(markup)
    assert set(p.tags) <= OWN_TAGS, f"injected elements: {set(p.tags) - OWN_TAGS}"
    names = {a for a, _ in p.attrs}
    assert not any(n.startswith("on") for n in names), f"event handler attributes: {names}"
    urls = [(v or "").strip().lower() for n, v in p.attrs if n in ("src", "href")]
    assert not any(u.startswith(("javascript:", "data:")) for u in urls), urls
    where = [v or "" for _, v in p.attrs] if as_attr else ["".join(p.text)]
    assert any(hostile in w for w in where), "the string does not come back as text"


@pytest.fixture(scope="module")
def frames():
    from server.playback import PlaybackFrame
    from server.records import bundled_scenarios

    sc = next(iter(bundled_scenarios().values()))
    return lambda phase: [
        PlaybackFrame(t_s=0.1 * i, scenario=sc, phase=phase if i % 2 else "nominal")
        for i in range(4)
    ]


@pytest.mark.parametrize("hostile", HOSTILE)
def test_viewer_phase_timeline_shows_phases_as_text(frames, hostile):
    from server.playback_gui import _timeline_html

    out = _timeline_html(frames(hostile), 0.1)
    _assert_inert(out, hostile)  # the legend
    _assert_inert(out, hostile, as_attr=True)  # the tooltip


@pytest.mark.parametrize("hostile", HOSTILE)
def test_markdown_text_renders_literally(hostile):
    from markdown_it import MarkdownIt

    from server.md import md_text

    md = MarkdownIt("commonmark", {"html": True})
    out = md.render(f"phase: **{md_text(hostile)}** · {md_text(hostile)}")
    p = _parse(out)
    assert set(p.tags) <= {"p", "strong"}, p.tags
    assert "".join(p.text).count(hostile) == 2


@pytest.mark.parametrize("h", HOSTILE)
def test_viewer_markdown_builders_escape(h):
    from markdown_it import MarkdownIt

    from server.playback_gui import _info_text
    from server.records import bundled_scenarios, describe
    from server.whatif import summarize, summary_markdown

    md = MarkdownIt("commonmark", {"html": True}).enable("table")
    sc = next(iter(bundled_scenarios().values()))
    from ecmp_viz.geometry.sets import compute_sets

    sets = compute_sets(sc.frame, sc.constraints)
    outs = [
        _info_text({"limiting": h, "limiting_distance": 0.01, "in_feasible": False}),
        summary_markdown(h, sc.frame, summarize(sc.frame, sets, sc.k_nom), {"cop": "CoP"}),
        describe(sc),
    ]
    for out in outs[:2]:
        p = _parse(md.render(out))
        assert set(p.tags) <= {"p", "br", "strong", "table", "thead", "tbody", "tr", "th", "td"}, (
            out
        )
        assert h in "".join(p.text), out
    assert "<" not in outs[2]


@pytest.mark.parametrize("hostile", HOSTILE)
def test_report_html_escapes_summary_strings(hostile):
    from ecmp_viz.analysis.report import phase_timeline, summary_table

    summary = {
        "frames": 3,
        "analysed_frames": 3,
        "warnings": [hostile],
        "limiting_constraint": {hostile: 0.5},
        "pushes": [
            {
                "t_start_s": 0.1,
                "t_end_s": 0.2,
                "peak_N": 10.0,
                "impulse_Ns": 1.0,
                "direction_deg": 0.0,
                "source": hostile,
            }
        ],
    }
    _assert_inert(summary_table(summary), hostile)
    tl = phase_timeline([{"phase": hostile, "t_start": 0.0, "t_end": 1.0}], 1.0)
    _assert_inert(tl, hostile)


@pytest.mark.parametrize("hostile", HOSTILE)
def test_batch_index_escapes_log_strings(hostile):
    from ecmp_viz.pipeline.batch_report import render_index

    rows = [
        {
            "log": hostile,
            "status": "ok",
            "result_dir": hostile,
            "policy": hostile,
            "robot": hostile,
            "fell": False,
            f"phase_{hostile}_s": 1.0,
        },
        {"log": hostile, "status": "error", "error": hostile},
    ]
    out = render_index(rows, {"computed": hostile, "skipped": 0, "executor": hostile})
    _assert_inert(out, hostile)
    # the report link is relative: no scheme can come from a result_dir
    hrefs = [v or "" for n, v in _parse(out).attrs if n == "href"]
    assert all(":" not in h.split("/")[0] for h in hrefs), hrefs
