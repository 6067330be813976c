"""The headless-browser precondition shared by the report tests.

A test that needs Chromium calls :func:`require_browser` (or uses a fixture around it): it skips
when Playwright or Chromium is missing, and fails instead when PLANTWISE_REQUIRE_BROWSER=1 (CI).
"""

from __future__ import annotations

import importlib.util
import os

import pytest

from plantwise.errors import MissingDependencyError
from plantwise.report import find_chromium

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def require_browser() -> None:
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
