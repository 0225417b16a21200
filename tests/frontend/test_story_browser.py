"""Issue 6's "must show" story in one browser test: an operator, lab staff and support in three
headless Chromium contexts against one app of its own (``tests/backend/test_story.py`` is the same
story over the API).

The app: the simulated rig's chessboard in air at half size (a new board pose every pair), the
live pipeline on (so the switch to the new calibration is seen), the built-in canister simulator
in air. In order: the operator logs in and watches live frames arrive (raw: no calibration yet),
verges with the Rig view's slider and sees the angles change, homes; captures a chessboard session
and runs the stereo job through the Calibrate wizard to a draft version; lab staff approve and
activate it in Calibrations; the operator's Live view then says it uses that version and shows the
rectified images and the disparity; the Telemetry chart grows; the canister is heated
(``PUT /api/sim/controller``) until ``cpu_warning`` shows in both top bars and the operator
acknowledges it; support sees no ``[data-control]`` on any view.

Screenshots ``story-NN-...`` at each step; each step's time is logged (``--log-cli-level=INFO``).
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from typing import Any

import pytest

from tests.backend.story_steps import Steps
from tests.frontend.apps import chessboard_app
from tests.frontend.browser import DESKTOP, PHONE, screenshot
from tests.frontend.pages import (
    PATIENCE_MS,
    alarm_line,
    calibrate_chessboard,
    drag_slider_to,
    frames_move,
    log_in,
    open_view,
    text_of,
)

pytestmark = pytest.mark.slow

HEAT = {"load": 0.72, "ambient_c": 15.0, "time_scale": 200.0}
"""The canister's computer loaded in 15 C air: its heat sink toward 15 + 0.99 x (10 + 55 x 0.72)
= 64.1 C, over the 60 C warning and under the 70 C critical alarm, while the canister's air stays
near 15 + 0.5 x (12 + 60 x 0.72) = 42.6 C, under its 45 C warning (``hw.serial.sim_physics``); at
200 times real time the heat sink's 600 s time constant takes 3 s."""

VIEWS = ("rig", "calibrate", "calibrations", "telemetry", "dives", "live")
"""Support's round, from the Live view it starts on and back to it."""


@pytest.fixture(scope="module")
def story(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """The app (see the module docstring), a user of each role, the cameras giving pairs."""
    with chessboard_app(tmp_path_factory.mktemp("story"), serial="sim?medium=air") as app:
        yield app


def _page(browser: Any, viewport: dict[str, int], errors: list[str]) -> Any:
    page = browser.new_context(viewport=viewport).new_page()
    page.set_default_timeout(PATIENCE_MS)
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    return page


def test_the_must_show_story_in_the_browser(browser: Any, story: dict[str, Any]) -> None:
    base, client, roles = story["url"], story["client"], story["roles"]
    steps = Steps()
    errors: list[str] = []
    operator = _page(browser, DESKTOP, errors)
    lab = _page(browser, DESKTOP, errors)
    support = _page(browser, PHONE, errors)
    try:
        # -- the operator logs in: live frames arrive, raw (no calibration yet) --------------
        log_in(operator, base, "operator", "operator-password")
        operator.get_by_test_id("view-live").wait_for()
        frames_move(operator)
        assert "raw" in operator.locator("figure.live-left figcaption").inner_text()
        assert "no calibration" in operator.get_by_test_id("live-calibration").inner_text()
        screenshot(operator, "story-01-live-raw")
        steps.done("log in, live frames")

        # -- the Rig view: the verge slider to -2 steps, the angles follow; home -------------
        open_view(operator, "rig")
        text_of(operator, "rig-position-L", "0")
        assert operator.get_by_test_id("rig-convergence").inner_text() == "0.00"
        drag_slider_to(operator, -2)
        operator.mouse.up()
        text_of(operator, "rig-position-L", "−2")
        text_of(operator, "rig-position-R", "−2")
        assert operator.get_by_test_id("rig-angle-L").inner_text() == "−11.25"
        assert operator.get_by_test_id("rig-convergence").inner_text() == "22.50"
        screenshot(operator, "story-02-rig-verged")
        operator.get_by_test_id("rig-home").click()
        text_of(operator, "rig-position-L", "0")
        text_of(operator, "rig-position-R", "0")
        text_of(operator, "rig-convergence", "0.00")
        text_of(operator, "rig-state", "idle")
        steps.done("verge and home")

        # -- the Calibrate wizard: capture, the stereo job, a draft version -------------------
        open_view(operator, "calibrate")
        version = calibrate_chessboard(operator, keep=4, shot="story-03-calibrate")
        steps.done(f"calibrate to draft v{version}")

        # -- lab staff approve and activate it ------------------------------------------------
        log_in(lab, base, "lab", "lab-password")
        open_view(lab, "calibrations")
        row = lab.get_by_test_id(f"version-row-{version}")
        row.get_by_test_id("version-state").filter(has_text="draft").wait_for()
        row.click()
        detail = lab.get_by_test_id("version-detail")
        detail.get_by_test_id("detail-title").filter(has_text=f"v{version}").wait_for()
        for change in ("approve", "activate"):
            lab.locator(f"[data-control=version-{change}]").click()
            lab.get_by_test_id("confirm-text").wait_for()
            lab.locator("[data-control=version-confirm]").click()
            state = "approved" if change == "approve" else "active"
            done = detail.locator(".form-message.done")
            done.filter(has_text=f"v{version} is now {state}").wait_for()
        row.get_by_test_id("version-state").filter(has_text="active").wait_for()
        screenshot(lab, "story-04-calibrations-active")
        steps.done("lab approves and activates")

        # -- the operator's Live view switches: that version, rectified, a disparity ----------
        open_view(operator, "live")
        calibration = operator.get_by_test_id("live-calibration")
        calibration.filter(has_text=f"calibration v{version} (exact, air)").wait_for()
        operator.locator("figure.live-left figcaption").filter(has_text="rectified").wait_for()
        operator.wait_for_function(
            "() => document.querySelector('[data-testid=live-disparity]')?.naturalWidth > 0"
        )
        assert operator.get_by_test_id("live-scale").locator(".scale-ticks span").count() >= 2
        screenshot(operator, "story-05-live-calibrated")
        steps.done("live uses the new version")

        # -- telemetry: the chart's newest points arrive --------------------------------------
        open_view(operator, "telemetry")
        chart = "document.querySelector('[data-testid=chart-temperatures]')"
        operator.wait_for_function(f"() => Number({chart}?.dataset.points) > 0")
        points = int(operator.get_by_test_id("chart-temperatures").get_attribute("data-points"))
        operator.wait_for_function(f"(n) => Number({chart}.dataset.points) >= n + 5", arg=points)
        screenshot(operator, "story-06-telemetry")
        steps.done("telemetry chart grows")

        # -- heat the canister: cpu_warning in both top bars; the operator acknowledges -------
        alarm_line(lab, "no active alarms")
        answer = client.put("/api/sim/controller", json=HEAT, headers=roles["operator"])
        assert answer.status_code == 200, answer.text
        alarm_line(operator, "1 active · 1 to acknowledge")
        alarm_line(lab, "1 active · 1 to acknowledge")
        row = operator.locator("[data-testid=alarm][data-rule=cpu_warning]")
        hot = re.compile(r"CPU heat sink hot: 6\d(\.\d)? C \(limit 60 C\)")
        row.filter(has_text=hot).filter(has_text="still active").wait_for()
        screenshot(operator, "story-07-alarm-operator")
        screenshot(lab, "story-07-alarm-lab")
        steps.done("heat: the alarm in both bars")
        row.get_by_test_id("acknowledge").click()
        row.get_by_test_id("acknowledged").filter(has_text="acknowledged by operator").wait_for()
        alarm_line(operator, "1 active alarm")
        alarm_line(lab, "1 active alarm")
        operator.evaluate("window.scrollTo(0, document.body.scrollHeight)")
        screenshot(operator, "story-08-alarm-acknowledged")
        steps.done("the operator acknowledges")

        # -- support: every view, no control that changes anything ----------------------------
        log_in(support, base, "support", "support-password")
        support.get_by_test_id("view-live").wait_for()
        alarm_line(support, "1 active alarm")
        assert support.locator("[data-control]").count() == 0
        for view in VIEWS:
            open_view(support, view)
            assert support.locator("[data-control]").count() == 0, view
        line = support.get_by_test_id("live-calibration")
        line.filter(has_text=f"calibration v{version} (exact, air)").wait_for()
        screenshot(support, "story-09-support-phone")
        steps.done("support sees no control")
    finally:
        client.put("/api/sim/controller", json={"load": 0.0}, headers=roles["operator"])
        for page in (operator, lab, support):
            page.context.close()
    assert not errors, f"a page raised: {errors}"
