"""Headless Debian Chromium driven by Playwright, for the dashboard's end-to-end tests.

Playwright's own browser builds are never downloaded (no ``playwright install``): the tests launch
``/usr/bin/chromium`` (``scripts/system-deps.sh`` installs it) with ``executable_path``, and skip
with the reason when it, the Python package or the built dashboard is missing.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

from backend.config import FRONTEND_DIR

CHROMIUM = "/usr/bin/chromium"
ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
]
"""Without the network flags Chromium tries Google's hosts at start, which this network refuses."""

ROOT = Path(__file__).resolve().parents[2]
SCREENSHOTS = Path(os.environ.get("VERGECAL_SCREENSHOTS") or ROOT / "build" / "screenshots")
"""Where the tests save their screenshots: ``build/screenshots`` (not tracked), or
``$VERGECAL_SCREENSHOTS`` (``make screenshots`` sets it to ``docs/img``: the docs' images)."""
DESKTOP = {"width": 1280, "height": 800}
PHONE = {"width": 390, "height": 844}


def require_browser() -> None:
    """Skip the calling test with the reason when the browser or the built dashboard is missing."""
    if not Path(CHROMIUM).exists() and shutil.which("chromium") is None:
        pytest.skip(f"no {CHROMIUM}: install Debian's chromium (scripts/system-deps.sh)")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        pytest.skip("the playwright package is missing: pip install -e '.[dev]'")
    if not (FRONTEND_DIR / "index.html").is_file():
        pytest.skip(f"the dashboard is not built ({FRONTEND_DIR}): run make frontend")


@contextmanager
def chromium() -> Iterator[Any]:
    """A headless Chromium (``playwright.sync_api.Browser``) until the block ends."""
    from playwright.sync_api import sync_playwright

    executable = CHROMIUM if Path(CHROMIUM).exists() else shutil.which("chromium")
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=executable, args=ARGS)
        try:
            yield browser
        finally:
            browser.close()


def screenshot(page: Any, name: str) -> Path:
    """Save the page as ``SCREENSHOTS/NAME.png`` (``make screenshots``: the docs' images)."""
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    path = SCREENSHOTS / f"{name}.png"
    page.screenshot(path=str(path))
    return path
