"""Headless Chromium: a real report renders with every image and no console error; a broken one does not.

Skipped when Playwright or Chromium is missing, unless PLANTWISE_REQUIRE_BROWSER=1.
"""

from __future__ import annotations

import numpy as np
import pytest
from support.browser import PNG_SIGNATURE, require_browser

from plantwise.errors import MissingDependencyError
from plantwise.models import StateSpace
from plantwise.report import Report, figures, render_check
from plantwise.workflows import boiler_house


@pytest.fixture
def browser() -> None:
    require_browser()


def test_report_renders_every_image_without_console_errors(browser, tmp_path):
    plant = boiler_house(Ts=0.25)
    full = plant.global_model()
    first_order = StateSpace([[0.9]], [[0.1]], [[1.0]], Ts=0.25, input_names=["FF"], output_names=["p"])
    report = Report("Browser check", subtitle="boiler house")
    report.section("Plant", "Structure of the plant.")
    report.figure(figures.plant_diagram(plant), caption="Plant")
    report.section("Models")
    report.figure(figures.bode({"plant": full, "first order": first_order}), caption="Bode")
    report.figure(figures.step_responses({"plant": full}, n_samples=200), caption="Steps")
    report.figure(figures.singular_values(np.logspace(0, -4, 8), order=3), caption="Singular values")
    report.table([{"unit": name, "states": unit.model.n_states} for name, unit in plant.submodels.items()])
    path = report.write(tmp_path / "report.html")

    check = render_check(path, screenshot=tmp_path / "page.png")

    assert check.n_images == 4
    assert check.broken_images == []
    assert check.console_errors == []
    assert check.ok
    assert check.screenshot == tmp_path / "page.png"
    data = check.screenshot.read_bytes()
    assert data.startswith(PNG_SIGNATURE) and len(data) > 10_000


def test_broken_image_and_throwing_script_are_reported(browser, tmp_path):
    path = tmp_path / "broken.html"
    path.write_text(
        '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>broken</title></head><body>'
        '<img src="data:image/png;base64,AAAA" alt="corrupt">'
        '<img src="missing.png" alt="missing file">'
        '<img src="https://example.invalid/x.png" alt="external">'
        '<script>throw new Error("boom from the page");</script>'
        "</body></html>",
        encoding="utf-8",
    )
    check = render_check(path, timeout=20.0)
    assert check.n_images == 3
    assert sorted(check.broken_images) == ["corrupt", "external", "missing file"]
    assert any("boom from the page" in message for message in check.console_errors)
    assert not check.ok and check.screenshot is None


def test_missing_chromium_is_a_missing_dependency_error(tmp_path, monkeypatch):
    path = Report("t").write(tmp_path / "r.html")
    monkeypatch.setenv("PLANTWISE_CHROMIUM", str(tmp_path / "no-such-chromium"))
    with pytest.raises(MissingDependencyError, match="PLANTWISE_CHROMIUM"):
        render_check(path)
