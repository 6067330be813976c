"""Reports of a plant-wide run: figures, one self-contained HTML page, and a browser check.

:mod:`~plantwise.report.figures` draws the plant, frequency and step
responses, reductions, validation and alarms as matplotlib figures (the
``plot`` extra); :class:`Report` collects sections, tables and figures into
one HTML file with nothing outside it; :func:`render_check` opens that file
in headless Chromium to confirm it renders (Playwright, the ``test`` extra).
"""

from plantwise.report.browser import BrowserCheck, find_chromium, render_check
from plantwise.report.figures import (
    alarm_timeline,
    bode,
    plant_diagram,
    reduced_vs_full,
    singular_values,
    step_responses,
    validation,
)
from plantwise.report.html import Report

__all__ = [
    "Report",
    "BrowserCheck",
    "render_check",
    "find_chromium",
    "plant_diagram",
    "bode",
    "step_responses",
    "singular_values",
    "reduced_vs_full",
    "validation",
    "alarm_timeline",
]
