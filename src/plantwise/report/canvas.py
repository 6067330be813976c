"""A matplotlib figure on its own Agg canvas, outside ``pyplot``'s registry (thread-safe, no display)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from plantwise._optional import import_optional

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["figure", "INACTIVE"]

INACTIVE = "0.85"
"""Face colour of switched-off units."""


def figure(width: float, height: float) -> Figure:
    """A constrained-layout figure on an Agg canvas; MissingDependencyError without matplotlib."""
    import_optional("matplotlib", "plot")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig
