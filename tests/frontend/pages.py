"""Steps of the dashboard's browser tests shared by every view's test module."""

from __future__ import annotations

import re
from typing import Any

from tests.frontend.browser import screenshot

PATIENCE_MS = 60_000
"""How long to wait for the page to get somewhere (a hang guard, not a limit)."""


def log_in(page: Any, base: str, user: str, password: str) -> None:
    """Open the dashboard at ``base`` and log in (the log-in form's labels and button)."""
    page.goto(base + "/")
    page.get_by_label("User").fill(user)
    page.get_by_label("Password").fill(password)
    page.get_by_role("button", name="Log in").click()


def wait_for_live(page: Any) -> None:
    """Until the live view shows frames (every image set) and the top bar says connected."""
    for name in ("left", "right", "disparity"):
        page.wait_for_function(
            f"() => document.querySelector('[data-testid=live-{name}]')?.naturalWidth > 0"
        )
    page.wait_for_function(
        "() => document.querySelector('[data-testid=connection-state]')?.textContent"
        " === 'connected'"
    )


def open_view(page: Any, view: str) -> None:
    """Click the view's link in the navigation and wait for the view (``live``, ``rig``, ...)."""
    page.locator(f"nav a[data-view={view}]").click()
    page.get_by_test_id(f"view-{view}").wait_for()


def frames_move(page: Any, more: int = 2) -> None:
    """Until the Live view has shown ``more`` frames after its first one (the counter moves)."""
    shown = "Number(document.querySelector('[data-testid=view-live]')?.dataset.shown ?? 0)"
    page.wait_for_function(f"() => {shown} >= 1")
    page.wait_for_function(f"(n) => {shown} >= n", arg=page.evaluate(f"() => {shown}") + more)


def alarm_line(page: Any, text: str) -> None:
    """Until the top bar's alarm pill reads exactly ``text`` ("no active alarms",
    "1 active · 1 to acknowledge")."""
    pill = page.get_by_test_id("alarm-count")
    pill.filter(has_text=re.compile(f"^{re.escape(text)}$")).wait_for()


def calibrate_step(page: Any, name: str, timeout_ms: float = PATIENCE_MS) -> None:
    """Until the Calibrate wizard is at step ``name`` (``setup``, ``capture``, ``run``, ...)."""
    page.wait_for_function(
        "(name) => document.querySelector('[data-testid=view-calibrate]')?.dataset.step === name",
        arg=name,
        timeout=timeout_ms,
    )


def calibrate_chessboard(page: Any, *, keep: int, shot: str) -> int:
    """Drive the open Calibrate wizard through a 9x6 / 34 mm chessboard session in air: grab until
    ``keep`` pairs are kept, finish, wait for the stereo job's results; the draft version's id.
    Screenshots ``SHOT-capture`` and ``SHOT-results``."""
    calibrate_step(page, "setup")
    page.get_by_test_id("cal-verge").filter(has_text="S = 0 steps").wait_for()
    page.locator("[data-control=cal-board]").fill("9x6")
    page.locator("[data-control=cal-square]").fill("34")
    page.locator("[data-control=cal-medium]").select_option("air")
    page.locator("[data-control=cal-start]").click()
    calibrate_step(page, "capture")
    idle = (
        "() => !document.querySelector('[data-control=cal-grab]').disabled && !/grabbing/"
        ".test(document.querySelector('[data-testid=cal-grab-line]').textContent)"
    )
    for _ in range(5 * keep):
        if int(page.get_by_test_id("cal-pairs").inner_text()) >= keep:
            break
        page.locator("[data-control=cal-grab]").click()
        page.wait_for_function(idle)
    assert int(page.get_by_test_id("cal-pairs").inner_text()) >= keep
    screenshot(page, f"{shot}-capture")
    page.locator("[data-control=cal-finish]").click()
    calibrate_step(page, "results", timeout_ms=5 * PATIENCE_MS)
    page.get_by_test_id("cal-rms").filter(has_text="px").wait_for()
    line = page.get_by_test_id("cal-version").inner_text()
    found = re.search(r"draft version (\d+)", line)
    assert found, line
    page.evaluate("window.scrollTo(0, 0)")
    screenshot(page, f"{shot}-results")
    return int(found.group(1))


def text_of(page: Any, testid: str, expected: str) -> None:
    """Wait until the element ``testid`` reads ``expected``."""
    page.wait_for_function(
        "([id, want]) => document.querySelector(`[data-testid=${id}]`)?.textContent === want",
        arg=[testid, expected],
    )


def drag_slider_to(page: Any, value: int) -> None:
    """Press on the slider's thumb and move the mouse until it reads ``value``; do not release."""
    slider = page.get_by_test_id("rig-slider")
    box = slider.bounding_box()
    low, high = float(slider.get_attribute("min")), float(slider.get_attribute("max"))
    now = float(slider.input_value())
    y = box["y"] + box["height"] / 2
    x = box["x"] + 8 + (box["width"] - 16) * (now - low) / (high - low)  # the thumb's centre
    page.mouse.move(x, y)
    page.mouse.down()
    direction = -1 if value < now else 1
    for _ in range(int(box["width"])):
        if int(slider.input_value()) == value:
            return
        x += direction * 2
        page.mouse.move(x, y)
    raise AssertionError(f"the slider never read {value}: {slider.input_value()}")


def scroll_to(locator: Any, attempts: int = 5) -> None:
    """Scroll ``locator`` into view, again when the view re-rendered it meanwhile (the alarm
    lists are rebuilt at every telemetry message: the element found can be detached)."""
    from playwright.sync_api import Error as PlaywrightError

    for _ in range(attempts - 1):
        try:
            locator.scroll_into_view_if_needed()
            return
        except PlaywrightError as exc:
            if "not attached" not in str(exc):
                raise
    locator.scroll_into_view_if_needed()
