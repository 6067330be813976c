"""``plantwise report --screenshot`` on a small plant: every figure loads in headless Chromium, no console error.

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


@pytest.fixture
def browser() -> None:
    require_browser()


def test_report_command_renders_every_figure_without_console_errors(browser, demo1, tmp_path):
    paths = copy_demo(demo1, tmp_path / "data")
    out = tmp_path / "out"
    shot = out / "report.png"
    result = CliRunner().invoke(cli, [str(a) for a in (
        "report", paths["plant"], paths["step_test"], paths["routine"], "--validation", paths["validation"],
        "--monitor", paths["monitoring"], "--store", tmp_path / "models.db", "--output", out, "--screenshot", shot)],
        catch_exceptions=False)
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout.strip().splitlines()[-1])
    html = (out / "report.html").read_text(encoding="utf-8")
    assert summary["figures"] == len(re.findall(r"<img\s", html)) >= 5
    assert summary["broken"] == [] and summary["console_errors"] == []
    assert summary["screenshot"] == str(shot)
    data = shot.read_bytes()
    assert data.startswith(PNG_SIGNATURE) and len(data) > 10_000
