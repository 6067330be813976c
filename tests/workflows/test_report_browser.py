"""``plantwise report --screenshot`` on a small plant: every figure loads in headless Chromium, no console error.

Skipped when Playwright or Chromium is missing, unless PLANTWISE_REQUIRE_BROWSER=1.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re

import pytest
from click.testing import CliRunner

from plantwise.cli import cli
from plantwise.errors import MissingDependencyError
from plantwise.report import find_chromium
from support.workflow_demo import copy_demo

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def browser() -> None:
    reason = None
    if importlib.util.find_spec("playwright") is None:
        reason = "playwright is not installed (pip install 'plantwise[test]')"
    else:
        try:
            find_chromium()
        except MissingDependencyError as exc:
            reason = str(exc)
    if reason is not None:
        if os.environ.get("PLANTWISE_REQUIRE_BROWSER") == "1":
            pytest.fail(f"PLANTWISE_REQUIRE_BROWSER=1 but {reason}")
        pytest.skip(reason)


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
