"""The plant diagram: submodels as boxes in layers (longest path from the inputs), connections as arrows.

Cycles are broken deterministically (greedy Eades-Lin-Smyth order, ties in the order the units
were added); feedback arrows are curved below the boxes; optional groups (e.g. the parallel
units of a reduction group) are framed as columns.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from plantwise.errors import StructureError
from plantwise.plant import Plant
from plantwise.plant.expressions import resolve
from plantwise.report.canvas import INACTIVE as _INACTIVE
from plantwise.report.canvas import figure as _figure

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["plant_diagram", "signal_edges"]


def signal_edges(plant: Plant) -> list[tuple[str, str, str, str]]:
    """Every connection of a plant as (source node, target node, source signal, target signal).

    Parameters
    ----------
    plant : Plant

    Returns
    -------
    list of tuple of str
        One entry per pair of connected signals (patterns resolved), nodes
        named ``in:w`` (external input), ``unit:name`` and ``out:z`` (plant
        output), signals as in the plant (``unit.signal``, ``w``, ``z``).
    """
    sources = plant.sources()
    known = set(sources)
    cache: dict[str, list[str]] = {}

    def node(signal: str) -> str:
        return f"unit:{signal.split('.', 1)[0]}" if "." in signal else f"in:{signal}"

    found: list[tuple[str, str, str, str]] = []
    for target, terms in [*plant.connections.items(), *((f"out:{z}", t) for z, t in plant.outputs.items())]:
        dst = target if target.startswith("out:") else f"unit:{target.split('.', 1)[0]}"
        found += [(node(src), dst, src, target.removeprefix("out:")) for src in resolve(terms, sources, known, cache)]
    return found


def _edges(plant: Plant) -> list[tuple[str, str]]:
    """Distinct (source node, target node) pairs; nodes are 'in:w', 'unit:name', 'out:z'."""
    return list(dict.fromkeys((a, b) for a, b, _, _ in signal_edges(plant)))


def _acyclic_order(nodes: list[str], edges: list[tuple[str, str]]) -> list[str]:
    """A node order whose backward edges form a small feedback set (Eades, Lin & Smyth 1993).

    Repeatedly take a sink to the back or a source to the front; when neither
    is left, the node with the largest out-degree minus in-degree goes to the
    front. Ties go to the earlier node in ``nodes``, so the order is deterministic.
    """
    succ: dict[str, set[str]] = {n: set() for n in nodes}
    pred: dict[str, set[str]] = {n: set() for n in nodes}
    for a, b in edges:
        if a != b:
            succ[a].add(b)
            pred[b].add(a)
    alive = dict.fromkeys(nodes)
    front: list[str] = []
    back: list[str] = []

    def degree(n: str, table: dict[str, set[str]]) -> int:
        return sum(m in alive for m in table[n])

    while alive:
        sink = next((n for n in alive if degree(n, succ) == 0), None)
        if sink is not None:
            back.append(sink)
            del alive[sink]
            continue
        source = next((n for n in alive if degree(n, pred) == 0), None)
        if source is None:
            source = max(alive, key=lambda n: degree(n, succ) - degree(n, pred))
        front.append(source)
        del alive[source]
    return front + back[::-1]


def _layers(nodes: list[str], edges: list[tuple[str, str]]) -> dict[str, int]:
    """Longest-path layers over the edges that go forward in :func:`_acyclic_order`."""
    rank = {n: i for i, n in enumerate(_acyclic_order(nodes, edges))}
    layer = {n: 0 if n.startswith("in:") else 1 for n in nodes}
    for a, b in sorted(edges, key=lambda edge: rank[edge[0]]):
        if rank[b] > rank[a]:
            layer[b] = max(layer[b], layer[a] + 1)
    last = max([layer[n] for n in nodes if n.startswith("unit:")], default=0) + 1
    layer.update({n: last for n in nodes if n.startswith("out:")})
    return layer


def _columns(
    plant: Plant, nodes: list[str], layer: dict[str, int], groups: Mapping[str, Sequence[str]] | None
) -> tuple[list[list[str]], list[str | None]]:
    """Node columns left to right and the group name of each column (None outside groups)."""
    inputs = [n for n in nodes if n.startswith("in:")]
    outputs = [n for n in nodes if n.startswith("out:")]
    units = [n for n in nodes if n.startswith("unit:")]
    if groups is None:
        middle = [[n for n in units if layer[n] == k] for k in sorted({layer[n] for n in units})]
        labels: list[str | None] = [None] * len(middle)
    else:
        seen: set[str] = set()
        middle, labels = [], []
        for name, members in groups.items():
            missing = [m for m in members if m not in plant]
            if missing:
                raise StructureError(f"group {name!r} names units the plant does not have: {missing}.")
            column = [f"unit:{m}" for m in members if f"unit:{m}" not in seen]
            seen.update(column)
            middle.append(sorted(column, key=lambda n: (layer[n], units.index(n))))
            labels.append(str(name))
        rest = [n for n in units if n not in seen]
        if rest:
            middle.append(sorted(rest, key=lambda n: (layer[n], units.index(n))))
            labels.append("other")
    columns = [inputs, *middle, outputs] if inputs or outputs else middle
    labels = [None, *labels, None] if inputs or outputs else labels
    return columns, labels


def _order_by_barycentre(columns: list[list[str]], edges: list[tuple[str, str]], grouped: bool) -> None:
    """One left-to-right sweep ordering each column by the mean row of its predecessors."""
    if grouped:
        return
    row: dict[str, float] = {n: float(i) for i, n in enumerate(columns[0])}
    preds: dict[str, list[str]] = {}
    for a, b in edges:
        preds.setdefault(b, []).append(a)
    for column in columns[1:]:
        given = {n: i for i, n in enumerate(column)}

        def key(n: str) -> tuple[float, int]:
            known = [row[p] for p in preds.get(n, []) if p in row]
            return (float(np.mean(known)) if known else np.inf, given[n])

        column.sort(key=key)
        row.update({n: float(i) for i, n in enumerate(column)})


def plant_diagram(plant: Plant, groups: Mapping[str, Sequence[str]] | None = None) -> Figure:
    """Block diagram of a plant: units as boxes, external signals as dots, connections as arrows.

    Parameters
    ----------
    plant : Plant
        The plant; switched-off units are drawn grey with a dashed border.
    groups : mapping str -> sequence of str, optional
        Group name -> unit names (e.g. one boiler house each). Each group is
        one column with a shaded background; units in no group form a last
        column "other". Default: columns are the layers below.

    Returns
    -------
    Figure
        External inputs on the left, outputs on the right. Patches carry
        gids ``unit:<name>``, ``input:<name>``, ``output:<name>``,
        ``group:<name>`` and ``edge:<source node>-><target node>`` (nodes
        ``in:w``, ``unit:name``, ``out:z``) for inspection.

    Notes
    -----
    Without groups, a unit's column is the longest path to it from the
    external inputs (Sugiyama-style layering). Cycles are broken first with
    the greedy feedback-arc-set heuristic of Eades, Lin & Smyth (1993), ties
    resolved in the plant's order (units as added), so the layout is
    deterministic; the feedback edges are drawn as curved arrows below the
    boxes and left out of the layering. Each column is ordered by the mean
    row of its predecessors (one barycentre sweep). One arrow is drawn per
    pair of connected nodes however many signals they exchange; a unit
    feeding itself gets a loop.
    The figure grows with the number of units and the fonts shrink, so
    plants of 20-50 units stay legible.
    """
    if not isinstance(plant, Plant):
        raise StructureError(f"plant_diagram needs a Plant; got {type(plant).__name__}.")
    units = plant.submodels
    nodes = [f"in:{w}" for w in plant.inputs] + [f"unit:{u}" for u in units] + [f"out:{z}" for z in plant.outputs]
    edges = _edges(plant)
    layer = _layers(nodes, edges)
    columns, labels = _columns(plant, nodes, layer, groups)
    _order_by_barycentre(columns, edges, groups is not None)

    height = max((len(c) for c in columns), default=1)
    n_units = len(units)
    font = float(np.clip(9.5 - n_units / 8, 5.0, 9.0))
    dx, box_w, box_h = 1.0, 0.72, 0.56
    pos: dict[str, tuple[float, float]] = {}
    for c, column in enumerate(columns):
        offset = (height - len(column)) / 2
        for r, n in enumerate(column):
            pos[n] = (c * dx, -(offset + r))
    fig = _figure(float(np.clip(1.7 * len(columns), 4.0, 28.0)), float(np.clip(0.5 * height + 1.0, 2.5, 28.0)))
    from matplotlib.patches import Circle, FancyArrowPatch, FancyBboxPatch

    ax = fig.subplots()
    ax.set_axis_off()
    for c, label in enumerate(labels):
        if label is None:
            continue
        ax.add_patch(FancyBboxPatch((c * dx - 0.45, -height + 0.6), 0.9, height - 0.15,
                                    boxstyle="round,pad=0.02", fc="#eef3fa", ec="#b8c7dd", lw=0.8,
                                    zorder=0, gid=f"group:{label}"))
        ax.text(c * dx, 0.5, label, ha="center", va="bottom", fontsize=font + 0.5, weight="bold")
    for name, unit in units.items():
        x, y = pos[f"unit:{name}"]
        ax.add_patch(FancyBboxPatch(
            (x - box_w / 2, y - box_h / 2), box_w, box_h, boxstyle="round,pad=0.02",
            fc="white" if unit.active else _INACTIVE, ec="#2b4c7e" if unit.active else "0.55",
            ls="-" if unit.active else "--", lw=1.0, zorder=2, gid=f"unit:{name}",
        ))
        ax.text(x, y, name if unit.active else f"{name}\n(off)", ha="center", va="center",
                fontsize=font, color="black" if unit.active else "0.4", zorder=3, clip_on=True)
    for kind, side in (("in", -1), ("out", 1)):
        for n in (n for n in nodes if n.startswith(f"{kind}:")):
            x, y = pos[n]
            ax.add_patch(Circle((x, y), 0.06, fc="#2b4c7e", ec="none", zorder=2,
                                gid=f"{'input' if kind == 'in' else 'output'}:{n[len(kind) + 1:]}"))
            ax.text(x + 0.1 * side, y, n[len(kind) + 1:], ha="left" if side > 0 else "right",
                    va="center", fontsize=font)

    def anchor(n: str, side: int) -> tuple[float, float]:
        x, y = pos[n]
        return (x + side * box_w / 2, y) if n.startswith("unit:") else (x, y)

    for a, b in edges:
        inactive = any(n.startswith("unit:") and not units[n[5:]].active for n in (a, b))
        color = "0.65" if inactive else "#44546a"
        if a == b:
            x, y = pos[a]
            start, end, style = (x + box_w / 2, y + box_h / 4), (x + box_w / 2, y - box_h / 4), "arc3,rad=-1.6"
        elif pos[b][0] > pos[a][0]:
            start, end, style = anchor(a, 1), anchor(b, -1), "arc3,rad=0.0"
        else:  # feedback or same column: from bottom to bottom, bending below
            (xa, ya), (xb, yb) = pos[a], pos[b]
            start, end, style = (xa, ya - box_h / 2), (xb, yb - box_h / 2), "arc3,rad=-0.3"
            color = "0.65" if inactive else "#b0622d"
        ax.add_patch(FancyArrowPatch(start, end, arrowstyle="-|>", mutation_scale=7, lw=0.7, color=color,
                                     connectionstyle=style, shrinkA=2, shrinkB=2, zorder=1,
                                     ls="--" if inactive else "-", gid=f"edge:{a}->{b}"))
    ax.set_xlim(-0.8, (len(columns) - 1) * dx + 0.8)
    ax.set_ylim(-height + 0.2, 1.0)
    ax.set_title(plant.name or "plant", fontsize=font + 1.5)
    return fig
