"""Headless Chromium: a real report renders with every image and no console error; a broken one does not;
tables sort and filter, plant-map boxes open.

Skipped when Playwright or Chromium is missing, unless PLANTWISE_REQUIRE_BROWSER=1.
"""

from __future__ import annotations

import numpy as np
import pytest
from support.browser import PNG_SIGNATURE, require_browser

from plantwise.errors import MissingDependencyError
from plantwise.models import StateSpace
from plantwise.report import Link, Report, figures, open_page, render_check
from plantwise.workflows import boiler_house, network_spec, steam_network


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


def _interactive_page(tmp_path):
    plant = steam_network(network_spec(houses=3))
    groups = {f"h{h}": [f"h{h}_boiler{b}" for b in (1, 2, 3)] for h in (1, 2, 3)}
    report = Report("Interactive")
    report.section("Plant")
    report.plant_map(plant, groups=groups, unit_href={"main": "main.html"})
    report.section("Units")
    fits = {name: (7 * i) % 11 + 0.5 for i, name in enumerate(plant.submodels)}
    report.table([{"unit": Link(n, f"{n}.html"), "fit": f, "note": None if i % 4 else "x"}
                  for i, (n, f) in enumerate(fits.items())], interactive=True)
    return report.write(tmp_path / "interactive.html"), fits


def _column(page, col):
    return page.eval_on_selector_all(
        "table[data-pw-table] tbody tr:not([hidden])", f"rows => rows.map(r => r.cells[{col}].textContent)")


def test_clicking_a_header_sorts_and_typing_filters_the_rows(browser, tmp_path):
    path, fits = _interactive_page(tmp_path)
    with open_page(path) as (page, errors):
        header = page.locator("table[data-pw-table] th", has_text="fit")
        header.click()
        assert [float(v) for v in _column(page, 1)] == sorted(fits.values())
        assert header.get_attribute("aria-sort") == "ascending"
        header.click()
        assert [float(v) for v in _column(page, 1)] == sorted(fits.values(), reverse=True)
        page.locator("table[data-pw-table] th", has_text="note").click()
        assert _column(page, 2)[-1] == ""  # empty cells last
        page.fill(".pw-filter input", "h2 boiler")
        assert sorted(_column(page, 0)) == ["h2_boiler1", "h2_boiler2", "h2_boiler3"]
        assert page.text_content(".pw-filter output") == f"3 of {len(fits)} rows"
        page.fill(".pw-filter input", "")
        assert len(_column(page, 0)) == len(fits)
        assert errors == []


def test_clicking_a_house_opens_it_and_the_trail_leads_back(browser, tmp_path):
    path, _ = _interactive_page(tmp_path)
    with open_page(path) as (page, errors):
        view = page.locator(".pw-view")
        assert "h2_boiler1" not in view.inner_text()
        page.click('.pw-view [data-open="L2"]')
        assert all(u in view.inner_text() for u in ("h2_boiler1", "h2_header", "h2_pipe", "main"))
        assert page.inner_text(".pw-crumbs").split() == ["steam", "network", "\u203a", "h2"]
        page.click(".pw-crumbs button")
        assert "h2_boiler1" not in view.inner_text()
        page.focus('.pw-view [data-open="L3"]')
        page.keyboard.press("Enter")
        assert "h3_header" in view.inner_text()
        assert errors == []
