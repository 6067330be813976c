"""The plant as an opening diagram: houses and groups are boxes that open, connections aggregated per level.

A plant of a thousand units does not fit one drawing. Each unit gets a place in a
hierarchy (:func:`unit_paths`): its group (e.g. a reduction group of the plant
description), else the part of its name before a separator (``h3_boiler2`` in
``h3``), else the top level. Each level is one small inline SVG, laid out in
layers like :func:`plantwise.report.figures.plant_diagram`: the members of the
level as boxes (groups as stacked boxes that open when clicked, units as links to
their own pages), the plant's inputs and outputs as one box each, the neighbours
outside the level as dashed boxes, and one arrow per pair of boxes, thicker the
more signals it carries (their names in its tooltip). The top level is in the
page; the others wait in ``<template>`` elements until opened
(:mod:`plantwise.report.scripts`), so each box and arrow is written once per level
and the page grows with the plant, not with its square.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence

from plantwise.errors import StructureError
from plantwise.plant import Plant
from plantwise.report.diagram import _layers, _order_by_barycentre, signal_edges

__all__ = ["unit_paths", "plant_map"]

_W, _H, _ROW, _COL, _PAD = 150, 38, 52, 215, 24
_MAX_ROWS = 14  # a layer with more boxes wraps into several columns
_LABEL = 20  # characters shown in a box; the tooltip has the full name
_TIP_SIGNALS = 6  # signal names listed in an arrow's tooltip
_IN, _OUT = ("in",), ("out",)

_DEFS = (
    '<defs><marker id="pw-arrow" viewBox="0 0 10 10" refX="9" refY="5" markerWidth="9" markerHeight="9" markerUnits="userSpaceOnUse" '
    'orient="auto"><path d="M0,0L10,5L0,10z" fill="#44546a"/></marker>'
    '<marker id="pw-arrow-back" viewBox="0 0 10 10" refX="9" refY="5" markerWidth="9" markerHeight="9" markerUnits="userSpaceOnUse" '
    'orient="auto"><path d="M0,0L10,5L0,10z" fill="#b0622d"/></marker></defs>'
)

Key = tuple[str, ...]
Rect = tuple[float, float, float, float]


def unit_paths(
    units: Sequence[str],
    groups: Mapping[str, Sequence[str]] | None = None,
    separator: str | None = "_",
) -> dict[str, tuple[str, ...]]:
    """The place of each unit in the plant's hierarchy: the names of the boxes that hold it, outermost first.

    Parameters
    ----------
    units : sequence of str
        Unit names in the plant's order.
    groups : mapping str -> sequence of str, optional
        Group name -> its units (e.g. the reduction groups of the plant
        description). A group whose units share one name prefix sits inside
        that prefix's box (or is that box, when it has the prefix's name);
        any other group is a box at the top level.
    separator : str or None
        A unit in no group sits in the box named by the part of its name
        before the first ``separator``, when at least two units share that
        part; ``None``: no boxes from names.

    Returns
    -------
    dict of str to tuple of str
        Unit -> its boxes, outermost first; ``()`` for a unit at the top level.

    Raises
    ------
    StructureError
        A group names a unit that is not in ``units``, or a unit is in two groups.

    Examples
    --------
    >>> unit_paths(["h1_boiler1", "h1_boiler2", "h1_header", "main"], groups={"fired": ["h1_boiler1", "h1_boiler2"]})
    {'h1_boiler1': ('h1', 'fired'), 'h1_boiler2': ('h1', 'fired'), 'h1_header': ('h1',), 'main': ()}
    """
    names = list(units)

    def prefix(name: str) -> str | None:
        return name.split(separator, 1)[0] if separator and separator in name else None

    counts: dict[str, int] = {}
    for name in names:
        if (p := prefix(name)) is not None:
            counts[p] = counts.get(p, 0) + 1
    group_of: dict[str, tuple[str, ...]] = {}
    for group, members in (groups or {}).items():
        missing = [m for m in members if m not in names]
        if missing:
            raise StructureError(f"group {group!r} names units the plant does not have: {missing}.")
        twice = [m for m in members if m in group_of]
        if twice:
            raise StructureError(f"units {twice} are in group {group!r} and in another; give each unit one group.")
        prefixes = {prefix(m) for m in members}
        (shared,) = prefixes if len(prefixes) == 1 else (None,)
        path = (str(group),) if shared is None or shared == group else (shared, str(group))
        group_of.update(dict.fromkeys(members, path))
    paths = {}
    for name in names:
        p = prefix(name)
        paths[name] = group_of.get(name) or ((p,) if p is not None and counts[p] > 1 else ())
    return paths


def _short(text: str) -> str:
    return text if len(text) <= _LABEL else text[: _LABEL - 1] + "\u2026"


class _Level:
    """One level of the hierarchy: its members, the arrows between them and their neighbours, laid out."""

    def __init__(self, path: Key, paths: dict[str, Key], edges: list[tuple[str, str, str, str]]) -> None:
        self.path = path
        self.paths = paths
        self.arrows: dict[tuple[Key, Key], list[str]] = {}
        members = dict.fromkeys(r for u in paths if (r := self._rep(f"unit:{u}"))[0] != "outside")
        for a, b, src, dst in edges:
            ra, rb = self._rep(a), self._rep(b)
            if ra == rb or not ({ra[0], rb[0]} & {"unit", "group"}):
                continue
            self.arrows.setdefault((ra, rb), []).append(f"{src} \u2192 {dst}")
        ends = dict.fromkeys(k for pair in self.arrows for k in pair)
        self.nodes = [k for k in (_IN, *members, *(k for k in ends if k[0] == "outside"), _OUT)
                      if k in ends or k in members]

    def _rep(self, node: str) -> Key:
        """The box standing for a node of the full diagram at this level."""
        if node.startswith("in:"):
            return _IN
        if node.startswith("out:"):
            return _OUT
        unit = node[5:]
        q, p = self.paths[unit], self.path
        k = next((i for i, (a, b) in enumerate(zip(p, q)) if a != b), min(len(p), len(q)))
        if k < len(p):
            return ("outside", "group", *q[: k + 1]) if len(q) > k else ("outside", "unit", unit)
        return ("group", *q[: k + 1]) if len(q) > k else ("unit", unit)

    def layout(self) -> tuple[dict[Key, tuple[float, float]], list[list[Key]]]:
        """Top-left corner of every box (layers left to right) and the layers too tall for one column.

        A layer of more than ``_MAX_ROWS`` boxes wraps into several columns side by side.
        """
        name = {k: ("in:" if k == _IN else "out:" if k == _OUT else f"unit:{i}") for i, k in enumerate(self.nodes)}
        back = {v: k for k, v in name.items()}
        pairs = [(name[a], name[b]) for a, b in self.arrows]
        layer = _layers(list(name.values()), pairs)
        columns = [[n for n in name.values() if layer[n] == k] for k in sorted(set(layer.values()))]
        _order_by_barycentre(columns, pairs, grouped=False)
        wrapped = [col[i:i + _MAX_ROWS] for col in columns for i in range(0, len(col), _MAX_ROWS)]
        rows = max(len(c) for c in wrapped)
        pos = {back[n]: (_PAD + c * _COL, _PAD + ((rows - len(col)) / 2 + r) * _ROW)
               for c, col in enumerate(wrapped) for r, n in enumerate(col)}
        return pos, [[back[n] for n in col] for col in columns if len(col) > _MAX_ROWS]


def _count(paths: dict[str, Key], group: Key) -> int:
    return sum(1 for q in paths.values() if q[: len(group)] == group)


def _box(key: Key, x: float, y: float, level_id: dict[Key, str], paths: dict[str, Key], plant: Plant,
         unit_href: Mapping[str, str], signals: int) -> str:
    """One box as SVG: a group opens, a unit links to its page, the plant's inputs and outputs are dark."""
    outside = key[0] == "outside"
    kind, rest = (key[1], key[2:]) if outside else (key[0], key[1:])
    dash = ' stroke-dasharray="5 3"' if outside else ""
    if kind in ("in", "out"):
        title = f"the plant's {'inputs' if kind == 'in' else 'outputs'}: {signals} signal(s) at this level"
        body = (f'<rect x="{x}" y="{y}" width="{_W}" height="{_H}" rx="6" fill="#2b4c7e"/>'
                f'<text x="{x + _W / 2}" y="{y + 16}" fill="white">plant {"inputs" if kind == "in" else "outputs"}'
                f'</text><text x="{x + _W / 2}" y="{y + 31}" fill="white" font-size="10">{signals} signals</text>')
        return f"<g><title>{html.escape(title)}</title>{body}</g>"
    if kind == "group":
        n = _count(paths, tuple(rest))
        label, sub = rest[-1], f"{n} units"
        opens = f' data-open="{level_id[tuple(rest)]}" tabindex="0" role="button"'
        body = (f'<rect x="{x + 4}" y="{y + 4}" width="{_W}" height="{_H}" rx="6" fill="#d5e0ef" stroke="#2b4c7e"'
                f'{dash}/><rect x="{x}" y="{y}" width="{_W}" height="{_H}" rx="6" fill="#eef3fa" stroke="#2b4c7e" '
                f'stroke-width="1.6"{dash}/>')
        tip = f"{'/'.join(rest)}: {n} units; click to open"
    else:
        unit = rest[0]
        active = plant.submodels[unit].active
        label, sub, opens = unit, "" if active else "off", ""
        fill = ("#f7f9fb" if outside else "white") if active else "#d9d9d9"
        stroke, pattern = ("#2b4c7e", dash) if active else ("#8c8c8c", ' stroke-dasharray="3 3"')
        body = f'<rect x="{x}" y="{y}" width="{_W}" height="{_H}" rx="6" fill="{fill}" stroke="{stroke}"{pattern}/>'
        tip = f"{unit}{'' if active else ' (off)'}" + ("; click for its page" if unit in unit_href else "")
    texts = (f'<text x="{x + _W / 2}" y="{y + (16 if sub else 23)}">{html.escape(_short(label))}</text>'
             + (f'<text x="{x + _W / 2}" y="{y + 31}" font-size="10" fill="#566577">{sub}</text>' if sub else ""))
    element = f'<g{opens} aria-label="{html.escape(tip)}"><title>{html.escape(tip)}</title>{body}{texts}</g>'
    if kind == "unit" and rest[0] in unit_href:
        return f'<a href="{html.escape(unit_href[rest[0]])}">{element}</a>'
    return element


def _arrow(a: Rect, b: Rect, signals: list[str], labels: tuple[str, str]) -> str:
    """A connection: forward arrows run right to left edge, the others (feedback) bend below the boxes."""
    (xa, ya, wa, ha), (xb, yb, wb, hb) = a, b
    width = 1.0 + min(3.0, math.log2(len(signals)))
    if xb > xa:
        x0, y0, x1, y1 = xa + wa, ya + ha / 2, xb, yb + hb / 2
        mid = (x0 + x1) / 2
        d, color, marker = f"M{x0:.0f},{y0:.0f} C{mid:.0f},{y0:.0f} {mid:.0f},{y1:.0f} {x1:.0f},{y1:.0f}", "#44546a", ""
    else:
        x0, y0, x1, y1 = xa + wa / 2, ya + ha, xb + wb / 2 + 8, yb + hb
        low = max(y0, y1) + 28
        d, color, marker = f"M{x0:.0f},{y0:.0f} C{x0:.0f},{low:.0f} {x1:.0f},{low:.0f} {x1:.0f},{y1:.0f}", "#b0622d", "-back"
    shown = ", ".join(signals[:_TIP_SIGNALS]) + (f", ... ({len(signals)} in all)" if len(signals) > _TIP_SIGNALS else "")
    tip = f"{labels[0]} \u2192 {labels[1]}: {shown}"
    return (f'<path d="{d}" fill="none" stroke="{color}" stroke-width="{width:.1f}" marker-end="url(#pw-arrow{marker})">'
            f"<title>{html.escape(tip)}</title></path>")


def _label(key: Key) -> str:
    if key in (_IN, _OUT):
        return "plant inputs" if key == _IN else "plant outputs"
    return "/".join(key[2:] if key[0] == "outside" else key[1:])


def _frames(pos: dict[Key, tuple[float, float]], blocks: list[list[Key]]) -> tuple[dict[Key, Rect], str]:
    """A frame around each wrapped layer: its rectangle by key ``("block", i)``, and the frames as SVG."""
    rects: dict[Key, Rect] = {}
    svg = []
    for i, members in enumerate(blocks):
        xs, ys = [pos[k][0] for k in members], [pos[k][1] for k in members]
        x, y = min(xs) - 10, min(ys) - 10
        w, h = max(xs) - min(xs) + _W + 24, max(ys) - min(ys) + _H + 24
        rects[("block", str(i))] = (x, y, w, h)
        tip = (f"{len(members)} boxes of one layer ({_label(members[0])} ... {_label(members[-1])}): their "
               "connections are drawn to this frame; open a box to see its own")
        svg.append(f'<g><title>{html.escape(tip)}</title><rect x="{x}" y="{y}" width="{w}" height="{h}" rx="8" '
                   'fill="#f4f6f9" stroke="#b8c7dd" stroke-dasharray="2 3"/></g>')
    return rects, "".join(svg)


def _svg(level: _Level, level_id: dict[Key, str], plant: Plant, unit_href: Mapping[str, str], title: str) -> str:
    pos, blocks = level.layout()
    frames, frame_svg = _frames(pos, blocks)
    block_of = {k: ("block", str(i)) for i, members in enumerate(blocks) for k in members}
    rect: dict[Key, Rect] = {**{k: (x, y, _W, _H) for k, (x, y) in pos.items()}, **frames}
    label = {k: _label(k) for k in pos} | {b: f"{len(blocks[int(b[1])])} boxes" for b in frames}
    drawn: dict[tuple[Key, Key], list[str]] = {}
    for (a, b), signals in level.arrows.items():
        ends = (a, b) if block_of.get(a, a) == block_of.get(b, b) else (block_of.get(a, a), block_of.get(b, b))
        drawn.setdefault(ends, []).extend(signals)
    width = max(x + w for x, _, w, _ in rect.values()) + _PAD
    height = max(y + h for _, y, _, h in rect.values()) + _PAD + 28
    signals = {k: len({s.split(" \u2192 ")[0 if k == _IN else 1] for (a, b), sig in level.arrows.items()
                       if k in (a, b) for s in sig}) for k in (_IN, _OUT)}
    arrows = "".join(_arrow(rect[a], rect[b], sig, (label[a], label[b])) for (a, b), sig in drawn.items())
    boxes = "".join(_box(k, *pos[k], level_id, level.paths, plant, unit_href, signals.get(k, 0)) for k in level.nodes)
    return (f'<svg viewBox="0 0 {width:.0f} {height:.0f}" width="{width:.0f}" height="{height:.0f}" role="img" '
            f'aria-label="{html.escape(title)}" font-size="12" text-anchor="middle">{_DEFS}{frame_svg}{arrows}{boxes}'
            "</svg>")


def plant_map(
    plant: Plant,
    groups: Mapping[str, Sequence[str]] | None = None,
    separator: str | None = "_",
    unit_href: Mapping[str, str] | None = None,
) -> str:
    """The plant as an HTML fragment: an SVG diagram per level of its hierarchy, the top level shown.

    Parameters
    ----------
    plant : Plant
        The plant; switched-off units are grey with a dashed border.
    groups : mapping str -> sequence of str, optional
        Boxes of units by name (e.g. the reduction groups), see :func:`unit_paths`.
    separator : str or None
        Units in no group are boxed by the part of their name before it (see :func:`unit_paths`).
    unit_href : mapping str -> str, optional
        Unit -> relative URL of its own page; its box links there.

    Returns
    -------
    str
        A ``<div class="pw-map">`` with the top level's ``<svg>``, one
        ``<template data-level=...>`` per group and a trail of the levels
        opened; :meth:`plantwise.report.Report.plant_map` adds it with the
        script that opens the boxes.

    Raises
    ------
    StructureError
        ``plant`` is not a Plant, or ``groups`` names unknown units or a unit twice.

    Notes
    -----
    A level's connections are those of the full plant with each end replaced
    by the box that holds it at that level (Sugiyama-style layers, cycles
    broken as in :func:`plantwise.report.figures.plant_diagram`); connections
    inside one box are not drawn at that level, and a neighbour outside the
    level is shown at the level the two share. At 1,000 units (200 houses of
    five) the fragment is about 1 MB.
    """
    if not isinstance(plant, Plant):
        raise StructureError(f"plant_map needs a Plant; got {type(plant).__name__}.")
    paths = unit_paths(list(plant.submodels), groups, separator)
    keys = [()] + list(dict.fromkeys(q[:k] for q in paths.values() for k in range(1, len(q) + 1)))
    level_id = {k: f"L{i}" for i, k in enumerate(keys)}
    touching: dict[Key, list[tuple[str, str, str, str]]] = {k: [] for k in keys}
    for edge in signal_edges(plant):
        ends = [paths[n[5:]] for n in edge[:2] if n.startswith("unit:")]
        for k in dict.fromkeys(q[:i] for q in ends for i in range(len(q) + 1)):
            touching[k].append(edge)
    hrefs = dict(unit_href or {})
    title = plant.name or "plant"
    svgs = {k: _svg(_Level(k, paths, touching[k]), level_id, plant, hrefs, " / ".join((title, *k))) for k in keys}
    templates = "".join(
        f'<template data-level="{level_id[k]}" data-parent="{level_id[k[:-1]]}" data-title="{html.escape(k[-1])}">'
        f"{svgs[k]}</template>" for k in keys[1:])
    return (f'<div class="pw-map" data-root="L0" data-title="{html.escape(title)}">'
            f'<nav class="pw-crumbs" aria-label="Level of the plant diagram"><strong>{html.escape(title)}</strong></nav>'
            f'<div class="pw-view">{svgs[()]}</div>'
            "<noscript><p>Groups open with JavaScript; the table of units lists every unit.</p></noscript>"
            f"{templates}</div>")
