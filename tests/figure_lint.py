"""The rules every figure a command writes keeps, checked on the figure's matplotlib objects
(its texts, not its pixels) as it is saved: conftest.py runs them on every figure any test
saves, so that each command's figures are checked by the tests that run it.

- the figure says what it shows: a suptitle, or a title on one of its panels;
- each panel with data names both axes, or shares the axis with a panel that names it (a
  colour bar, or a panel switched off, is none);
- no legend entry is empty or matplotlib's private ``_child``; none is repeated on a panel;
- no text reads ``None``, ``nan`` or an unformatted ``{…}``;
- the suptitle overlaps no panel, its plot or its title (a tall grid's top row under it).
"""

import re

#: A text that leaked from a value not there, or a format not filled.
LEAKED = re.compile(r"\bNone\b|\bnan\b|\{[^}]*\}")


def describe(fig) -> dict:
    """The figure's texts: its suptitle, and per panel its title, labels, tick labels and
    legend entries."""
    suptitle = fig._suptitle.get_text() if getattr(fig, "_suptitle", None) else ""
    panels = []
    for ax in fig.axes:
        legend = ax.get_legend()
        shared = {"xlabel": [o.get_xlabel() for o in ax.get_shared_x_axes().get_siblings(ax)],
                  "ylabel": [o.get_ylabel() for o in ax.get_shared_y_axes().get_siblings(ax)]}
        panels.append({
            "shared": shared, "label": ax.get_label(), "visible": ax.axison,
            "title": ax.get_title(),
            "xlabel": ax.get_xlabel(), "ylabel": ax.get_ylabel(),
            "zlabel": ax.get_zlabel() if hasattr(ax, "get_zlabel") else None,
            "xticks": [t.get_text() for t in ax.get_xticklabels()],
            "yticks": [t.get_text() for t in ax.get_yticklabels()],
            "legend": [t.get_text() for t in legend.get_texts()] if legend else [],
            "has_data": bool(ax.lines or ax.collections or ax.patches or ax.images)})
    legend = getattr(fig, "legends", [])
    return {"suptitle": suptitle, "panels": panels,
            "figure_legend": [t.get_text() for lg in legend for t in lg.get_texts()]}


def problems(fig) -> list[str]:
    """What in the figure breaks the rules above (empty: nothing)."""
    d = describe(fig)
    out = []
    titles = [d["suptitle"]] + [p["title"] for p in d["panels"]]
    if not any(t.strip() for t in titles):
        out.append("no title: neither a suptitle nor a panel's title")
    for k, p in enumerate(d["panels"]):
        name = f"panel {k} ({p['title'] or p['label'] or 'untitled'})"
        if p["label"] == "<colorbar>" or not p["visible"] or not p["has_data"]:
            continue
        for axis in ("xlabel", "ylabel"):
            if not any(label.strip() for label in [p[axis], *p["shared"][axis]]):
                out.append(f"{name}: no {axis}")
        entries = [e for e in p["legend"]]
        for e in entries:
            if not e.strip() or e.startswith("_"):
                out.append(f"{name}: a legend entry {e!r}")
        if len(set(entries)) != len(entries):
            out.append(f"{name}: a legend entry repeated: {entries}")
    texts = titles + d["figure_legend"] + [t for p in d["panels"] for t in (
        p["xlabel"], p["ylabel"], *p["legend"])]
    for t in texts:
        if LEAKED.search(t or ""):
            out.append(f"a text reads {t!r}")
    out += _suptitle_overlaps(fig)
    return out


def _suptitle_overlaps(fig) -> list[str]:
    title = getattr(fig, "_suptitle", None)
    if title is None or not title.get_text().strip():
        return []
    renderer = fig.canvas.get_renderer()
    box = title.get_window_extent(renderer)
    out = []
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        parts = [ax.get_window_extent(renderer)]
        if ax.title.get_text().strip():
            parts.append(ax.title.get_window_extent(renderer))
        if any(box.overlaps(part) for part in parts):
            out.append(f"the suptitle {title.get_text()!r} overlaps the panel "
                       f"{ax.title.get_text() or ax.get_label()!r}")
    return out
