"""Reports of a plant-wide run: figures, self-contained HTML pages, and a browser check.

:mod:`~plantwise.report.figures` draws the plant, frequency and step
responses, reductions, validation and alarms as matplotlib figures (the
``plot`` extra); :class:`Report` collects sections, tables (sortable and
filterable on request), figures, inline SVG charts (:func:`line_chart`) and
the opening plant map (:func:`plant_map`) into one HTML file with nothing
from outside; :func:`render_check` opens that file in headless Chromium to
confirm it renders (Playwright, the ``test`` extra).
"""

from plantwise.report.browser import BrowserCheck, find_chromium, open_page, render_check
from plantwise.report.figures import (
    alarm_timeline,
    bode,
    plant_diagram,
    reduced_vs_full,
    singular_values,
    step_responses,
    validation,
)
from plantwise.report.html import Link, Report
from plantwise.report.plant_map import plant_map, unit_paths
from plantwise.report.svgchart import line_chart

__all__ = [
    "Report",
    "Link",
    "plant_map",
    "unit_paths",
    "line_chart",
    "BrowserCheck",
    "render_check",
    "find_chromium",
    "open_page",
    "plant_diagram",
    "bode",
    "step_responses",
    "singular_values",
    "reduced_vs_full",
    "validation",
    "alarm_timeline",
]
