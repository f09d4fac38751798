"""How every report figure is written and checked (the chute, bodies and column-family reports).

- :data:`DPI` (PNG resolution, dots per inch), :data:`MIN_FONT_PT` (the smallest text of a figure,
  points) and :data:`FONTS` (matplotlib's text sizes, points: set for every report figure when this
  module is imported);
- :class:`FigureBytes`: the PNG bytes of a figure with its SVG twin in ``.svg``; :func:`_png`: a
  matplotlib figure as FigureBytes (a 256-colour PNG at DPI and an SVG), the figure closed;
- :func:`render_figures`: ``(name, fn, caption)`` drawn into ``fig_<name>.png`` / ``.svg`` of a folder;
- :func:`small_texts`, :func:`layout_problems`: the legibility and layout checks the report tests run
  on every figure.

Re-exported by :mod:`compare.report` (``report.DPI``, ``report._png``, ...), where the other modules
and the tests look them up.
"""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


DPI = 150              # PNG resolution (issue 13: ≥ 150 dpi for papers); an SVG is written beside each PNG
MIN_FONT_PT = 9.0      # no text in a report figure is smaller (legible at 100 % zoom at DPI)
# every report figure is drawn with these sizes (legends and ticks ≥ MIN_FONT_PT)
FONTS = {"font.size": 10.0, "axes.titlesize": 10.0, "axes.labelsize": 10.0, "xtick.labelsize": 9.5,
         "ytick.labelsize": 9.5, "legend.fontsize": 9.0, "legend.title_fontsize": 9.0, "figure.titlesize": 11.0}
plt.rcParams.update(FONTS)


class FigureBytes(bytes):
    """The PNG bytes of a report figure, with its vector twin in ``.svg`` (the bytes of an SVG
    file; None when it could not be made). Everything that handles a figure as PNG bytes keeps
    doing so; :func:`render_figures` writes both files."""

    svg: bytes | None = None


def small_texts(fig, min_pt: float = MIN_FONT_PT) -> list:
    """The visible texts of ``fig`` smaller than ``min_pt`` points: ``[(text, size)]``."""
    from matplotlib.text import Text
    out = []
    for t in fig.findobj(Text):
        if t.get_visible() and t.get_text().strip() and t.get_fontsize() < min_pt - 1e-9:
            out.append((t.get_text(), t.get_fontsize()))
    return out


def layout_problems(fig, slack_px: float = 1.0) -> list[str]:
    """What a reader would stumble over in ``fig``'s layout, from matplotlib's drawn text extents
    (display pixels, after a draw): titles (the figure's and every axes'), axis labels and legends
    that overlap one another; a legend that covers points of a line drawn in its own axes; a title
    wider than its axes' column. ``[]`` when none. Extents are shrunk by ``slack_px`` so that boxes
    that only touch do not count. Used by the report tests on every figure of a report."""
    fig.canvas.draw()
    r = fig.canvas.get_renderer()

    def box(artist):
        b = artist.get_window_extent(r)
        return b.expanded(1, 1).padded(-slack_px) if b.width > 2 * slack_px and b.height > 2 * slack_px else None

    items = []   # (description, bbox)
    if fig._suptitle is not None and fig._suptitle.get_text().strip():
        items.append((f"figure title {fig._suptitle.get_text()[:50]!r}", box(fig._suptitle)))
    for leg in fig.legends:
        items.append(("figure legend", box(leg)))
    out = []
    for i, ax in enumerate(fig.axes):
        if not ax.get_visible():
            continue
        for t in (ax.title, ax._left_title, ax._right_title):
            if t.get_visible() and t.get_text().strip():
                items.append((f"axes {i} title {t.get_text()[:50]!r}", box(t)))
                tb, ab = t.get_window_extent(r), ax.get_window_extent(r)
                if tb.width > ab.width * 1.15 + 20 and len(fig.axes) > 1:
                    out.append(f"axes {i} title {t.get_text()[:50]!r} is {tb.width / ab.width:.1f}× its axes' width")
        for t, what in ((ax.xaxis.label, "x label"), (ax.yaxis.label, "y label")):
            if t.get_visible() and t.get_text().strip():
                items.append((f"axes {i} {what} {t.get_text()[:40]!r}", box(t)))
        leg = ax.get_legend()
        if leg is not None and leg.get_visible():
            lb = box(leg)
            items.append((f"axes {i} legend", lb))
            inside = lb is not None and ax.bbox.contains((lb.x0 + lb.x1) / 2, (lb.y0 + lb.y1) / 2)
            if inside and not (lb.x0 >= ax.bbox.x0 - 2 and lb.x1 <= ax.bbox.x1 + 2
                               and lb.y0 >= ax.bbox.y0 - 2 and lb.y1 <= ax.bbox.y1 + 2):
                out.append(f"axes {i} legend runs past its axes")
            if inside:   # a legend drawn over its own axes: the curves it names must stay visible
                for ln in ax.get_lines():
                    if not ln.get_visible() or len(ln.get_xydata()) < 2:
                        continue
                    xy = ax.transData.transform(ln.get_xydata())
                    xy = xy[np.isfinite(xy).all(axis=1)]
                    hit = (xy[:, 0] > lb.x0) & (xy[:, 0] < lb.x1) & (xy[:, 1] > lb.y0) & (xy[:, 1] < lb.y1)
                    if hit.any() and ln.get_label() and not str(ln.get_label()).startswith("_"):
                        out.append(f"axes {i} legend covers {int(hit.sum())} point(s) of the line "
                                   f"{str(ln.get_label())[:40]!r}")
    items = [(d, b) for d, b in items if b is not None]
    for a in range(len(items)):
        for b in range(a + 1, len(items)):
            if items[a][1].overlaps(items[b][1]):
                out.append(f"{items[a][0]} overlaps {items[b][0]}")
    return out


def _png(fig) -> FigureBytes:
    """PNG bytes of a figure at :data:`DPI`, reduced to a 256-colour palette (about 3× smaller;
    line plots lose nothing visible), with the SVG of the same figure in ``.svg`` (point clouds
    are drawn rasterized, so the SVG stays small)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, bbox_inches="tight")
    svg = io.BytesIO()
    try:
        fig.savefig(svg, format="svg", dpi=DPI, bbox_inches="tight", metadata={"Date": None})
        svg_bytes = svg.getvalue()
    except Exception:  # noqa: BLE001 — the PNG is the figure; a failed SVG is only missing
        svg_bytes = None
    plt.close(fig)
    png = buf.getvalue()
    try:
        from PIL import Image
        im = Image.open(io.BytesIO(png)).convert("RGB")
        out = io.BytesIO()
        im.quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE).save(
            out, format="PNG", optimize=True, dpi=(DPI, DPI))
        png = out.getvalue()
    except Exception:  # noqa: BLE001 — Pillow is a matplotlib dependency; fall back to the plain PNG
        pass
    fb = FigureBytes(png)
    fb.svg = svg_bytes
    return fb


def render_figures(cr, folder: Path, figures, progress=None) -> list:
    """Draw ``figures`` (``(name, fn, caption)``, ``fn(cr)`` → PNG bytes or None when it does not
    apply) into ``folder/fig_<name>.png`` and, where the figure has one (:class:`FigureBytes`), its
    vector twin ``folder/fig_<name>.svg``; returns ``[(name, png or None, caption)]``, a figure that
    fails becoming a caption that says why (one broken figure must not lose the report).
    ``progress(text)``, when given, is told ``figure i/n NAME`` before each figure is drawn."""
    figs = []
    figures = list(figures)
    for i, (name, fn, caption) in enumerate(figures, 1):
        if progress is not None:
            progress(f"figure {i}/{len(figures)} {name}")
        try:
            png = fn(cr)
        except Exception as e:  # noqa: BLE001 — one broken figure must not lose the report
            plt.close("all")
            figs.append((name, None, f"figure '{name}' could not be drawn: {type(e).__name__}: {e}"))
            continue
        if png is not None:
            (folder / f"fig_{name}.png").write_bytes(png)
            svg = getattr(png, "svg", None)
            if svg:
                (folder / f"fig_{name}.svg").write_bytes(svg)
            figs.append((name, png, caption))
    return figs
