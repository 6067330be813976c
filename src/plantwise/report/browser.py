"""Open a report in headless Chromium and check that it renders (images load, no script errors) or use it.

:func:`render_check` loads a page and reports; :func:`open_page` hands the
loaded page over, to click, type and read it (the report's tests do).

Uses Playwright for Python (the ``test`` extra) driving the system's Chromium
(``PLANTWISE_CHROMIUM`` or ``chromium`` on the PATH); Playwright's own browser
downloads are never needed. Requests leaving the file (``http:``, ``https:``,
...) are blocked, so a report that is not self-contained shows up as broken
images or console errors.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from plantwise._optional import import_optional
from plantwise.errors import DataError, MissingDependencyError

__all__ = ["BrowserCheck", "render_check", "find_chromium", "open_page"]

_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]

_IMAGES = """() => Array.from(document.images).map(
    img => ({alt: img.alt, loaded: img.complete && img.naturalWidth > 0}))"""


@dataclass(frozen=True)
class BrowserCheck:
    """What headless Chromium saw of a page.

    Attributes
    ----------
    n_images : int
        Number of ``<img>`` elements.
    broken_images : list of str
        Alt texts of images that did not load (not complete or naturalWidth 0).
    console_errors : list of str
        Console messages of type error and uncaught page errors, in order.
    screenshot : Path or None
        The full-page screenshot, if one was asked for.
    """

    n_images: int
    broken_images: list[str]
    console_errors: list[str]
    screenshot: Path | None

    @property
    def ok(self) -> bool:
        """Every image loaded and nothing was logged as an error."""
        return not self.broken_images and not self.console_errors


def find_chromium() -> Path:
    """The Chromium executable: ``$PLANTWISE_CHROMIUM``, else ``chromium`` on the PATH.

    ``PLANTWISE_CHROMIUM`` may be a path or a command name; it is looked up
    like a command (:func:`shutil.which`).

    Returns
    -------
    Path
        The executable :func:`render_check` starts.

    Raises
    ------
    MissingDependencyError
        If neither names an existing executable.

    Notes
    -----
    Part of checking the HTML report, not of the seed's methods.
    """
    configured = os.environ.get("PLANTWISE_CHROMIUM")
    found = shutil.which(configured) if configured else shutil.which("chromium")
    if found is None:
        where = f"PLANTWISE_CHROMIUM={configured!r} is not an executable" if configured else "no `chromium` on the PATH"
        raise MissingDependencyError(
            f"Chromium is needed to check a report ({where}); install it (Debian: `apt-get install chromium`) "
            "or set PLANTWISE_CHROMIUM to its path."
        )
    return Path(found)


@contextmanager
def open_page(html_path: str | os.PathLike[str], timeout: float = 30.0) -> Iterator[tuple[Any, list[str]]]:
    """Open an HTML file in headless Chromium and hand over the page, e.g. to click and type in it.

    Parameters
    ----------
    html_path : path
        The page.
    timeout : float
        Seconds allowed for starting the browser and for each action.

    Yields
    ------
    (playwright.sync_api.Page, list of str)
        The loaded page and the console errors and uncaught page errors so
        far (the list grows while the page is used). Requests leaving the
        file system are aborted.

    Raises
    ------
    DataError
        If ``html_path`` is not a file or ``timeout`` is not positive.
    MissingDependencyError
        If Playwright or Chromium is missing, or Chromium does not start.
    """
    page_path = Path(html_path).resolve()
    if not page_path.is_file():
        raise DataError(f"no HTML file at {page_path}; write the report first.")
    if not timeout > 0:
        raise DataError(f"timeout must be a positive number of seconds; got {timeout!r}.")
    executable = find_chromium()
    import_optional("playwright", "test")
    from playwright.sync_api import Error as PlaywrightError
    from playwright.sync_api import sync_playwright

    milliseconds = 1000.0 * timeout
    errors: list[str] = []
    with sync_playwright() as pw:
        try:
            browser = pw.chromium.launch(
                executable_path=str(executable), args=_ARGS, headless=True, timeout=milliseconds
            )
        except PlaywrightError as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise MissingDependencyError(f"Chromium at {executable} did not start: {first}") from None
        try:
            page = browser.new_page()
            page.set_default_timeout(milliseconds)
            page.route(
                "**/*",
                lambda route: route.continue_() if route.request.url.startswith("file:") else route.abort(),
            )
            page.on("console", lambda message: errors.append(message.text) if message.type == "error" else None)
            page.on("pageerror", lambda exc: errors.append(str(exc)))
            page.goto(page_path.as_uri(), wait_until="load")
            yield page, errors
        finally:
            browser.close()


def render_check(
    html_path: str | os.PathLike[str],
    screenshot: str | os.PathLike[str] | None = None,
    timeout: float = 30.0,
) -> BrowserCheck:
    """Load an HTML file in headless Chromium and report broken images and console errors.

    Parameters
    ----------
    html_path : path
        The page, e.g. from :meth:`plantwise.report.Report.write`.
    screenshot : path, optional
        Where to save a full-page PNG screenshot.
    timeout : float
        Seconds allowed for starting the browser and for loading the page.

    Returns
    -------
    BrowserCheck

    Raises
    ------
    DataError
        If ``html_path`` is not a file.
    MissingDependencyError
        If Playwright or Chromium is missing, or Chromium does not start.
    """
    shot = None if screenshot is None else Path(screenshot)
    with open_page(html_path, timeout) as (page, errors):
        images = page.evaluate(_IMAGES)
        if shot is not None:
            page.screenshot(path=str(shot), full_page=True)
    return BrowserCheck(
        n_images=len(images),
        broken_images=[img["alt"] for img in images if not img["loaded"]],
        console_errors=errors,
        screenshot=shot,
    )
