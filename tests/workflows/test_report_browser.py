"""``plantwise report --screenshot`` on a small plant: every figure loads in headless Chromium, no console error;
the units table sorts and filters, a house opens in the plant map, a unit's page opens from the table.

Skipped when Playwright or Chromium is missing, unless PLANTWISE_REQUIRE_BROWSER=1.
"""

from __future__ import annotations

import json
import re

import pytest
from click.testing import CliRunner
from support.browser import PNG_SIGNATURE, require_browser
from support.workflow_demo import copy_demo

from plantwise.cli import cli
from plantwise.report import open_page


@pytest.fixture(scope="module")
def reported(demo1, tmp_path_factory):
    """The report command run once on the one-house demo: (output folder, screenshot, its JSON summary)."""
    require_browser()
    tmp_path = tmp_path_factory.mktemp("report_browser")
    paths = copy_demo(demo1, tmp_path / "data")
    out = tmp_path / "out"
    shot = out / "report.png"
    result = CliRunner().invoke(cli, [str(a) for a in (
        "report", paths["plant"], paths["step_test"], paths["routine"], "--validation", paths["validation"],
        "--monitor", paths["monitoring"], "--store", tmp_path / "models.db", "--output", out, "--screenshot", shot)],
        catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return out, shot, json.loads(result.stdout.strip().splitlines()[-1])


def test_report_command_renders_every_figure_without_console_errors(reported):
    out, shot, summary = reported
    html = (out / "report.html").read_text(encoding="utf-8")
    assert summary["figures"] == len(re.findall(r"<img\s", html)) >= 5
    assert summary["broken"] == [] and summary["console_errors"] == []
    assert summary["screenshot"] == str(shot)
    data = shot.read_bytes()
    assert data.startswith(PNG_SIGNATURE) and len(data) > 10_000


def _units_column(page, col):
    """The texts of one column of the page's first interactive table, rows shown only, in order."""
    return page.evaluate("""col => Array.from(document.querySelector("table[data-pw-table]").tBodies[0].rows)
                            .filter(r => !r.hidden).map(r => r.cells[col].textContent)""", col)


def test_units_table_sorts_and_filters_and_the_house_opens(reported):
    out, _, _ = reported
    with open_page(out / "report.html") as (page, errors):
        units = page.locator("table[data-pw-table]").first
        heads = units.locator("th").all_inner_texts()
        fit = heads.index("simulation fit %")
        units.locator("th").nth(fit).click()
        values = [float(v) for v in _units_column(page, fit) if v and v != "nan"]
        assert values == sorted(values) and len(values) >= 5
        page.locator(".pw-filter input").first.fill("boiler")
        assert sorted(_units_column(page, 0)) == ["h1_boiler1", "h1_boiler2", "h1_boiler3"]
        page.click('.pw-view [data-open="L1"]')
        assert "h1_header" in page.inner_text(".pw-view")
        with page.expect_navigation():
            units.locator("a", has_text="h1_boiler2").click()
        assert page.url.endswith("units/h1_boiler2.html")
        assert page.locator("figure.chart svg").count() >= 2
        assert errors == []
