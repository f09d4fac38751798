"""One page model and one renderer for every report (issue 25 item 5).

A report page is a :class:`Page`: a title, the description, status lines, a headline, notes, and
then its blocks in order (tables, figures, link lists, a footer). :func:`markdown` writes it as
CommonMark with GFM tables; the HTML page is that same Markdown rendered by markdown-it-py
(:func:`html_page`), with the figures embedded as PNG data and links pointing at the HTML pages.
So ``report.md`` and ``report.html`` cannot say different things: the HTML is the Markdown,
rendered.

Why markdown-it-py rather than two jinja2 templates: with templates the HTML and the Markdown stay
two texts to keep in step (what issue 25 found); rendering the one Markdown keeps one. markdown-it-py
is a maintained, pure-Python CommonMark implementation (the executablebooks project, used by
MyST and Jupyter); its ``html`` option stays off, so raw HTML in any text, ours or a case file's,
is shown as text, never interpreted.

Escaping: every text that is not our own markup goes through :func:`md_escape`, which escapes only
what Markdown would read as markup (emphasis, code, links through ``[``, table cells,
strike-through, a leading list, heading or rule marker) and writes ``&``, ``<``, ``>`` as entities.
"""

from __future__ import annotations

import base64
import re
from dataclasses import dataclass, field

import pandas as pd

CSS = """body{font-family:system-ui,sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;font-size:13px;margin:0.5em 0 1.5em}
td,th{border-bottom:1px solid #ddd;padding:3px 8px;text-align:left}
img{max-width:100%;border:1px solid #eee}
blockquote{background:#fff3cd;padding:0.1em 1em;border-left:4px solid #e0a800;margin:0.6em 0}
p:has(> img) + p{font-size:13px;color:#555;margin-top:-0.5em}"""

# inline markup: emphasis, code, links and images (only through "[", escaped), table cells,
# strike-through; "(", ")", "#", "+" and "!" are plain text inside a line and stay as they are
_MD_INLINE = re.compile(r"([\\`*_\[\]|~])")
_MD_LINE_START = re.compile(r"^(?:[-=+](?=[-=\s]|$)|#|\d+(?=[.)](?:\s|$)))")   # item, rule, heading, ordered list


def md_escape(text) -> str:
    """Case-provided text (description, citation, reference notes, label, overrides, failure
    messages) made inert in Markdown: one line; ``&``, ``<``, ``>`` as HTML entities (no raw HTML,
    no autolink); every inline Markdown character backslash-escaped (no emphasis, link, image,
    code, table cell or strike-through; parentheses, "#", "+" and "!" stay, being markup only at the
    start of a line or after a "["); a leading list, heading, quote or rule marker escaped."""
    s = " ".join(str(text).split())
    s = s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    s = _MD_INLINE.sub(r"\\\1", s)
    m = _MD_LINE_START.match(s)
    if m:  # "1." → "1\.", "-" → "\-"
        s = s[:m.end()] + "\\" + s[m.end():] if s[0].isdigit() else "\\" + s
    return s


def md_table(df: pd.DataFrame) -> str:
    """A GFM table of ``df``: its column names as the header, every cell escaped."""
    cols = list(df.columns)
    lines = ["| " + " | ".join(md_escape(c) for c in cols) + " |", "|" + "---|" * len(cols)]
    for _, r in df.iterrows():
        lines.append("| " + " | ".join(md_escape(r[c]) for c in cols) + " |")
    return "\n".join(lines)


@dataclass
class Table:
    title: str
    frame: pd.DataFrame


@dataclass
class Figure:
    """A figure: ``png`` bytes (None: missing, ``caption`` says why), a file beside the page (the caller
    writes it): ``file``, default ``fig_<name>.png``; ``svg``: a ``fig_<name>.svg`` sits beside it."""

    name: str
    png: bytes | None
    caption: str
    svg: bool = False
    file: str | None = None


@dataclass
class Links:
    """A list of links to other pages: (text, page stem, remark); the Markdown page links
    ``<stem>.md``, the HTML page ``<stem>.html``."""

    items: list


@dataclass
class Page:
    """One report page. ``status``: (text, ok) lines (a line not ok is set apart as a warning);
    ``blocks``: :class:`Table`, :class:`Figure` and :class:`Links` in page order; ``footer``: one
    small line at the end (what generated the page, from what)."""

    title: str
    description: str = ""
    status: list = field(default_factory=list)
    headline: str = ""
    notes: list = field(default_factory=list)
    blocks: list = field(default_factory=list)
    footer: str = ""


def markdown(page: Page, *, for_html: bool = False) -> str:
    """The page as Markdown. ``for_html``: the variant :func:`html_page` renders (figures as embedded
    PNG data, links to the ``.html`` pages)."""
    md = [f"# {md_escape(page.title)}", ""]
    if page.description:
        md += [md_escape(page.description), ""]
    for line, ok in page.status:
        md += [md_escape(line) if ok else f"> **{md_escape(line)}**", ""]
    if page.headline:
        md += [f"**{md_escape(page.headline)}**", ""]
    if page.notes:
        md += [f"- {md_escape(n)}" for n in page.notes] + [""]
    for b in page.blocks:
        if isinstance(b, Table):
            md += [f"## {md_escape(b.title)}", "", md_table(b.frame), ""]
        elif isinstance(b, Figure):
            if b.png is None:
                md += [f"> **{md_escape(b.caption)}**", ""]
                continue
            src = ("data:image/png;base64," + base64.b64encode(b.png).decode()) if for_html else (
                b.file or f"fig_{b.name}.png")
            vec = f" ([SVG](fig_{b.name}.svg))" if b.svg else ""
            md += [f"![{md_escape(b.name)}]({src})", "", f"*{md_escape(b.caption)}*{vec}", ""]
        elif isinstance(b, Links):
            ext = ".html" if for_html else ".md"
            for text, stem, remark in b.items:
                other = f" ([{'Markdown' if for_html else 'HTML'}]({stem}{'.md' if for_html else '.html'}))"
                md.append(f"- [{md_escape(text)}]({stem}{ext}){other}" + (f" ({md_escape(remark)})" if remark else ""))
            md.append("")
        else:
            raise TypeError(f"a page block must be a Table, Figure or Links, got {type(b).__name__}")
    if page.footer:
        md += [f"*{md_escape(page.footer)}*", ""]
    return "\n".join(md)


def _renderer():
    from markdown_it import MarkdownIt
    return MarkdownIt("commonmark", {"html": False}).enable("table")


def html_page(page: Page) -> str:
    """The page as one self-contained HTML file: :func:`markdown` (``for_html``) rendered by
    markdown-it-py, with the stylesheet."""
    body = _renderer().render(markdown(page, for_html=True))
    from html import escape
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{escape(page.title)}</title>"
            f"<style>{CSS}</style></head><body>\n{body}</body></html>\n")


def write(page: Page, folder, stem: str = "report"):
    """Write ``<stem>.md`` and ``<stem>.html`` of ``page`` into ``folder``; returns the HTML path."""
    from pathlib import Path
    folder = Path(folder)
    (folder / f"{stem}.md").write_text(markdown(page), encoding="utf-8")
    path = folder / f"{stem}.html"
    path.write_text(html_page(page), encoding="utf-8")
    return path
