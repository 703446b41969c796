"""Layout defects of a matplotlib figure, found from the boxes its renderer gives every text.

``layout_problems(fig)`` draws the figure and reports, as sentences, (a) any visible text that
leaves the canvas, (b) two tick labels of one axis on top of each other, (c) titles, axis
labels (colorbar labels among them) and figure texts (the suptitle) on top of each other or of
any axes' tick labels. ``linmodel.infra.save_figure`` calls it on every figure before writing.

The module imports nothing from matplotlib: ``linmodel.infra`` imports it, and ``infra`` is
imported by every process of the project (model workers, engines), most of which never draw; a
text is recognised by what it can do (``get_text`` and ``get_window_extent``).
"""
from __future__ import annotations

SLACK = 1.0  # pixels: antialiasing and rounding of the boxes, not a visible defect


class FigureLayoutError(RuntimeError):
    """A figure that would be written with a layout defect; the message names the file and it."""


def layout_problems(fig, dpi=None) -> list[str]:
    """Human-readable layout defects of ``fig`` drawn at ``dpi`` (default: the figure's own, or
    the one ``savefig`` will use); an empty list when it is clean."""
    old = fig.get_dpi()
    if dpi is not None and dpi != "figure":
        fig.set_dpi(float(dpi))
    try:
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        return _problems(fig, renderer)
    finally:
        if fig.get_dpi() != old:
            fig.set_dpi(old)


def _problems(fig, renderer) -> list[str]:
    texts = _texts(fig)
    boxes = {id(t): t.get_window_extent(renderer) for _, _, t in texts}
    out = []
    canvas = fig.bbox
    for kind, owner, t in texts:
        b = boxes[id(t)]
        if (b.x0 < canvas.x0 - SLACK or b.y0 < canvas.y0 - SLACK or b.x1 > canvas.x1 + SLACK
                or b.y1 > canvas.y1 + SLACK):
            out.append(f"{_name(kind, owner, t)} leaves the canvas (its box {_px(b)}, the canvas {_px(canvas)})")
    ticks = [(kind, owner, t) for kind, owner, t in texts if kind.endswith("tick label")]
    by_axis = {}
    for kind, owner, t in ticks:
        by_axis.setdefault((kind, owner), []).append(t)
    for (kind, owner), group in by_axis.items():
        for a in range(len(group)):
            for b in range(a + 1, len(group)):
                if _overlap(boxes[id(group[a])], boxes[id(group[b])]):
                    out.append(f"{kind}s '{_short(group[a].get_text())}' and '{_short(group[b].get_text())}' of {owner} overlap")
    labels = [(kind, owner, t) for kind, owner, t in texts if kind in ("title", "axis label", "figure text")]
    for a in range(len(labels)):
        for b in range(a + 1, len(labels)):
            if _overlap(boxes[id(labels[a][2])], boxes[id(labels[b][2])]):
                out.append(f"{_name(*labels[a])} overlaps {_name(*labels[b])}")
        for tk in ticks:
            if _overlap(boxes[id(labels[a][2])], boxes[id(tk[2])]):
                out.append(f"{_name(*labels[a])} overlaps {_name(*tk)}")
    return out


def _texts(fig) -> list:
    """(kind, owner, artist) of every visible, non-empty text the figure draws."""
    out = []

    def add(kind, owner, t):
        if _is_text(t) and t.get_visible() and t.get_text().strip():
            out.append((kind, owner, t))

    for t in fig.texts:
        add("figure text", "the figure", t)
    for leg in getattr(fig, "legends", []):
        _add_legend(add, leg, "the figure")
    for n, ax in enumerate(fig.axes):
        if not ax.get_visible():
            continue
        owner = _axes_name(n, ax)
        for c in ax.get_children():  # the Text children that are not ax.texts: the three titles
            if _is_text(c) and c not in ax.texts:
                add("title", owner, c)
        for t in ax.texts:
            add("text", owner, t)
        _add_legend(add, ax.get_legend(), owner)
        if not ax.axison:
            continue
        for name, axis in (("x", ax.xaxis), ("y", ax.yaxis)):
            if not axis.get_visible():
                continue
            add("axis label", owner, axis.label)
            for t in _drawn_tick_labels(axis):
                add(f"{name} tick label", owner, t)
    return out


def _add_legend(add, leg, owner):
    if leg is None or not leg.get_visible():
        return
    for t in leg.get_texts():
        add("legend text", owner, t)
    add("legend title", owner, leg.get_title())


def _drawn_tick_labels(axis) -> list:
    """The tick labels of ``axis`` that the last draw put on the canvas: those of ticks inside
    the view interval (matplotlib keeps label objects for ticks outside it too)."""
    tr = axis.get_transform()
    lo, hi = sorted(tr.transform(list(axis.get_view_interval())))
    tol = 1e-10 * max(abs(hi - lo), 1e-300)
    out = []
    for locs, ticks in ((axis.get_majorticklocs(), axis.get_major_ticks), (axis.get_minorticklocs(),
                                                                          axis.get_minor_ticks)):
        locs = list(locs)
        for loc, tick in zip(locs, ticks(len(locs)) if locs else []):
            x = tr.transform([loc])[0]
            if not (lo - tol <= x <= hi + tol) or not tick.get_visible():
                continue
            out += [t for t in (tick.label1, tick.label2) if t.get_visible()]
    return out


def _is_text(a) -> bool:
    return hasattr(a, "get_text") and hasattr(a, "get_window_extent") and hasattr(a, "get_fontsize")


def _overlap(a, b) -> bool:
    return (min(a.x1, b.x1) - max(a.x0, b.x0) > SLACK) and (min(a.y1, b.y1) - max(a.y0, b.y0) > SLACK)


def _axes_name(n, ax) -> str:
    title = next((c.get_text() for c in ax.get_children() if _is_text(c) and c not in ax.texts and c.get_text()), "")
    label = title or ax.get_ylabel() or ax.get_xlabel()
    return f"axes {n}" + (f" ('{_short(label)}')" if label else "")


def _name(kind, owner, t) -> str:
    return f"{kind} '{_short(t.get_text())}'" + ("" if owner == "the figure" else f" of {owner}")


def _short(s: str, n: int = 60) -> str:
    s = " ".join(s.split())
    return s if len(s) <= n else s[: n - 3] + "..."


def _px(b) -> str:
    return f"x {b.x0:.0f}..{b.x1:.0f}, y {b.y0:.0f}..{b.y1:.0f} px"
