"""Small line charts as inline SVG, for pages written by the hundred (one per unit) where PNG figures cost too much.

A chart is a few kilobytes of text and takes well under a millisecond to
write, against tens of kilobytes and a tenth of a second for a matplotlib
PNG; it stays sharp at any zoom. It has axes with ticks (decades on a log
axis), one polyline per series, a legend and an optional vertical marker.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from plantwise.errors import DataError

__all__ = ["line_chart"]

_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f")
_LEFT, _RIGHT, _TOP, _BOTTOM = 58, 12, 26, 38


def _ticks(lo: float, hi: float, log: bool) -> list[float]:
    """Tick positions in axis units (log10 of the value on a log axis): decades, or 1-2-5 steps."""
    if log:
        step = max(1, math.ceil((math.floor(hi) - math.ceil(lo) + 1) / 6))
        return [float(k) for k in range(math.ceil(lo), math.floor(hi) + 1, step)]
    raw = (hi - lo) / 5
    base = 10.0 ** math.floor(math.log10(raw))
    step = next(m * base for m in (1, 2, 5, 10) if m * base >= raw)
    return [k * step for k in range(math.ceil(lo / step), math.floor(hi / step) + 1)]


def _label(value: float, log: bool) -> str:
    return f"1e{value:.0f}" if log and abs(value) > 2 else f"{10 ** value if log else value:.4g}"


def _axis_range(values: np.ndarray, log: bool) -> tuple[float, float]:
    lo, hi = float(values.min()), float(values.max())
    if hi - lo < 1e-12 * max(1.0, abs(hi)):
        lo, hi = lo - (0.5 if log else max(1.0, abs(lo)) * 0.1), hi + (0.5 if log else max(1.0, abs(hi)) * 0.1)
    return lo, hi


def line_chart(
    series: Mapping[str, tuple[Any, Any]],
    title: str = "",
    xlabel: str = "",
    ylabel: str = "",
    xlog: bool = False,
    ylog: bool = False,
    marker: float | None = None,
    size: tuple[int, int] = (440, 260),
) -> str:
    """Lines y(x) of one or several series as an ``<svg>`` element.

    Parameters
    ----------
    series : mapping str -> (array_like, array_like)
        Legend label -> (x, y), equal lengths, at least two points each.
    title, xlabel, ylabel : str
        Texts of the chart (escaped).
    xlog, ylog : bool
        Logarithmic axes; points that are not > 0 there are left out.
    marker : float, optional
        An x value marked by a dashed vertical line (e.g. the order chosen).
    size : (int, int)
        Width and height in CSS pixels.

    Returns
    -------
    str
        The SVG markup, for :meth:`plantwise.report.Report.chart`.

    Raises
    ------
    DataError
        No series, unequal lengths, fewer than two usable finite points in a series.

    Examples
    --------
    >>> svg = line_chart({"model": ([1, 10, 100], [2.0, 1.0, 0.1])}, xlog=True, ylog=True)
    >>> svg.startswith("<svg") and "<polyline" in svg
    True
    """
    if not isinstance(series, Mapping) or not series:
        raise DataError("line_chart needs a non-empty mapping label -> (x, y).")
    lines = {}
    for label, (x, y) in series.items():
        x, y = np.asarray(x, dtype=float).ravel(), np.asarray(y, dtype=float).ravel()
        if x.shape != y.shape:
            raise DataError(f"series {label!r}: x has {x.size} points and y {y.size}; give equal lengths.")
        keep = np.isfinite(x) & np.isfinite(y) & (x > 0 if xlog else True) & (y > 0 if ylog else True)
        if keep.sum() < 2:
            raise DataError(f"series {label!r} has fewer than two finite points{' > 0' if xlog or ylog else ''}.")
        lines[str(label)] = (np.log10(x[keep]) if xlog else x[keep], np.log10(y[keep]) if ylog else y[keep])
    (x0, x1) = _axis_range(np.concatenate([x for x, _ in lines.values()]), xlog)
    (y0, y1) = _axis_range(np.concatenate([y for _, y in lines.values()]), ylog)
    width, height = size
    plot_w, plot_h = width - _LEFT - _RIGHT, height - _TOP - _BOTTOM

    def px(x: float) -> float:
        return _LEFT + (x - x0) / (x1 - x0) * plot_w

    def py(y: float) -> float:
        return _TOP + (y1 - y) / (y1 - y0) * plot_h

    parts = [f'<rect x="{_LEFT}" y="{_TOP}" width="{plot_w}" height="{plot_h}" fill="white" stroke="#9aa5b1"/>']
    for t in _ticks(x0, x1, xlog):
        parts.append(f'<line x1="{px(t):.1f}" x2="{px(t):.1f}" y1="{_TOP}" y2="{_TOP + plot_h}" stroke="#e6e9ee"/>'
                     f'<text x="{px(t):.1f}" y="{_TOP + plot_h + 14}" text-anchor="middle">{_label(t, xlog)}</text>')
    for t in _ticks(y0, y1, ylog):
        parts.append(f'<line x1="{_LEFT}" x2="{_LEFT + plot_w}" y1="{py(t):.1f}" y2="{py(t):.1f}" stroke="#e6e9ee"/>'
                     f'<text x="{_LEFT - 4}" y="{py(t) + 4:.1f}" text-anchor="end">{_label(t, ylog)}</text>')
    if marker is not None and x0 <= (m := math.log10(marker) if xlog else marker) <= x1:
        parts.append(f'<line x1="{px(m):.1f}" x2="{px(m):.1f}" y1="{_TOP}" y2="{_TOP + plot_h}" stroke="#b0622d" '
                     'stroke-dasharray="4 3"/>')
    for k, (label, (x, y)) in enumerate(lines.items()):
        color = _COLORS[k % len(_COLORS)]
        points = " ".join(f"{px(a):.1f},{py(b):.1f}" for a, b in zip(x, y))
        parts.append(f'<polyline points="{points}" fill="none" stroke="{color}" stroke-width="1.5"/>'
                     f'<text x="{_LEFT + plot_w - 6}" y="{_TOP + 14 + 13 * k}" text-anchor="end" fill="{color}">'
                     f"{html.escape(label)}</text>")
    parts.append(f'<text x="{_LEFT + plot_w / 2}" y="{height - 6}" text-anchor="middle">{html.escape(xlabel)}</text>'
                 f'<text x="14" y="{_TOP + plot_h / 2}" text-anchor="middle" transform="rotate(-90 14 '
                 f'{_TOP + plot_h / 2})">{html.escape(ylabel)}</text>'
                 f'<text x="{_LEFT}" y="16" font-weight="600">{html.escape(title)}</text>')
    return (f'<svg viewBox="0 0 {width} {height}" width="{width}" height="{height}" role="img" '
            f'aria-label="{html.escape(title or "chart")}" font-size="10">' + "".join(parts) + "</svg>")
