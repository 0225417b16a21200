"""The dashboard in real headless Chromium against the real app on a real port (simulated rig).

The app, the browser and the page come from ``conftest.py`` (one app for every module).
Screenshots go to ``build/screenshots/`` (``make screenshots``: to ``docs/img/``).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, add_user, login
from tests.backend.service_helpers import app_settings, running_app
from tests.frontend.browser import DESKTOP, PHONE, screenshot
from tests.frontend.pages import PATIENCE_MS, log_in, wait_for_live

pytestmark = pytest.mark.slow


def test_a_wrong_password_shows_a_clear_error_and_stays_on_the_log_in(page: Any, base: str) -> None:
    page.goto(base + "/")
    screenshot(page, "dashboard-login")
    log_in(page, base, "admin", "not-the-password")
    error = page.get_by_test_id("login-error")
    error.filter(has_text="Log-in failed").wait_for()
    assert re.search(r"Log-in failed: .*(password|name)", error.inner_text(), re.I)
    assert page.get_by_label("Password").input_value() == ""
    assert page.get_by_test_id("view-live").count() == 0
    screenshot(page, "dashboard-login-error")


def test_live_frames_arrive_and_the_connection_says_connected(page: Any, base: str) -> None:
    log_in(page, base, "admin", ADMIN_PASSWORD)
    page.get_by_test_id("view-live").wait_for()
    wait_for_live(page)
    assert page.get_by_test_id("who").inner_text() == "admin · admin"
    first = page.get_by_test_id("live-left").get_attribute("src")
    page.wait_for_function(
        "(first) => document.querySelector('[data-testid=live-left]').src !== first", arg=first
    )
    page.wait_for_function(
        "() => parseFloat(document.querySelector('[data-testid=live-fps]').textContent) > 0"
    )
    assert float(page.get_by_test_id("live-pipeline-fps").inner_text()) > 0
    assert "rectified" in page.locator("figure.live-left figcaption").inner_text()
    assert "calibration v1" in page.get_by_test_id("live-calibration").inner_text()
    assert page.get_by_test_id("live-scale").locator(".scale-ticks span").count() >= 2
    assert page.get_by_test_id("live-stream-state").inner_text() == "connected"
    page.get_by_test_id("alarm-count").filter(has_text=re.compile(r"^1 active")).wait_for()
    # an admin sees the controls: STOP and the pipeline settings
    assert page.get_by_test_id("stop").is_visible()
    # at 1280 px the top bar is one row: every item's middle at the STOP button's height
    middles = page.evaluate(
        """() => [...document.querySelectorAll('header.topbar > *, .bar-right > *')]
             .filter((e) => e.getClientRects().length && !e.classList.contains('bar-right'))
             .map((e) => { const r = e.getBoundingClientRect(); return r.top + r.height / 2; })"""
    )
    assert max(middles) - min(middles) < 8, middles
    pill = page.get_by_test_id("alarm-count")  # and the alarm line whole, not cut short
    assert pill.evaluate("(e) => e.scrollWidth <= e.clientWidth"), pill.bounding_box()
    assert pill.get_attribute("title") == pill.inner_text()
    page.get_by_test_id("live-settings-form").wait_for()  # shown once the settings are read
    page.wait_for_timeout(1500)  # a few more frames, so the figures are not the first ones
    screenshot(page, "dashboard-live")


def test_the_page_shows_every_frame_the_pipeline_makes(page: Any, base: str) -> None:
    """Frames shown in the browser against results produced by the pipeline, over 6 results."""
    log_in(page, base, "admin", ADMIN_PASSWORD)
    view = page.get_by_test_id("view-live")
    page.wait_for_function(
        "() => Number(document.querySelector('[data-testid=view-live]')?.dataset.shown) >= 2"
    )
    shown0, index0 = int(view.get_attribute("data-shown")), int(view.get_attribute("data-index"))
    page.wait_for_function(
        "(i) => Number(document.querySelector('[data-testid=view-live]').dataset.index) >= i",
        arg=index0 + 6,
    )
    shown = int(view.get_attribute("data-shown")) - shown0
    produced = int(view.get_attribute("data-index")) - index0
    print(f"live view: {shown} frames shown / {produced} produced = {shown / produced:.2f}")
    assert shown / produced >= 0.8  # ack=true: each frame waits for the page, none piles up


def test_the_alarm_count_follows_the_telemetry_stream(page: Any, base: str) -> None:
    log_in(page, base, "admin", ADMIN_PASSWORD)
    count = page.get_by_test_id("alarm-count")
    count.filter(has_text=re.compile(r"^1 active · 1 to acknowledge$")).wait_for()
    assert count.get_attribute("class") == "pill big stale"  # a warning: amber
    with httpx.Client(base_url=base, timeout=60) as client:
        operator = login(client, "operator", "operator-password")
        active = client.get("/api/alarms", headers=operator).json()
        assert [a["rule"] for a in active] == ["cpu_warning"]
        answer = client.post(f"/api/alarms/{active[0]['id']}/acknowledge", headers=operator)
        assert answer.status_code == 200, answer.text
    count.filter(has_text=re.compile(r"^1 active alarm$")).wait_for()  # seen, still active


def test_a_session_that_the_service_ends_goes_back_to_the_log_in(page: Any, base: str) -> None:
    with httpx.Client(base_url=base, timeout=60) as client:
        admin = login(client, "admin", ADMIN_PASSWORD)
        add_user(client, admin, "temp", "operator", "temp-password")
        log_in(page, base, "temp", "temp-password")
        page.get_by_test_id("view-live").wait_for()
        # an admin disables the user: its token ends; the next request of the page gets 401
        answer = client.post("/api/users/temp/disable", headers=admin)
        assert answer.status_code == 200, answer.text
    # the Rig view reads /api/rig/state: 401. The page may have met its 401 already (the live
    # stream, the health poll) and be back at the log-in: then there is no link to click.
    page.evaluate("() => document.querySelector('nav a[data-view=rig]')?.click()")
    page.get_by_test_id("login-form").wait_for()
    assert "session ended" in page.get_by_test_id("login-error").inner_text()
    assert page.evaluate("() => sessionStorage.getItem('vergecal-token')") is None


def test_an_operator_changes_the_matcher_and_stops_the_motors(page: Any, base: str) -> None:
    log_in(page, base, "operator", "operator-password")
    page.get_by_test_id("live-settings-form").wait_for()
    page.get_by_test_id("live-settings-summary").filter(has_text="SGBM").wait_for()
    form = page.get_by_test_id("live-settings-form")
    form.locator("input[name=range_max]").fill("0.3")  # below the minimum, 0.5 m
    form.get_by_role("button", name="Apply").click()
    message = form.locator(".form-message.error")
    message.wait_for()
    line = message.inner_text()
    assert re.match(r"matcher(\.range_m)?: .*range_m must satisfy 0 < min < max", line), line
    assert "\n" not in line
    form.locator("input[name=range_max]").fill("10")
    form.locator("select[name=algorithm]").select_option("bm")
    form.locator("input[name=block_size]").fill("15")
    form.get_by_role("button", name="Apply").click()
    page.get_by_test_id("live-settings-summary").filter(has_text="BM block 15").wait_for()
    form.locator("select[name=algorithm]").select_option("sgbm")
    form.locator("input[name=block_size]").fill("5")
    form.get_by_role("button", name="Apply").click()
    page.get_by_test_id("live-settings-summary").filter(has_text="SGBM block 5").wait_for()
    page.get_by_test_id("stop").click()  # the top bar's STOP: both axes stop
    page.locator(".bar-message").filter(has_text="motors stopped").wait_for()


def test_a_support_user_sees_no_control_that_changes_anything(browser: Any, base: str) -> None:
    context = browser.new_context(viewport=PHONE)
    page = context.new_page()
    page.set_default_timeout(PATIENCE_MS)
    try:
        log_in(page, base, "support", "support-password")
        page.get_by_test_id("view-live").wait_for()
        wait_for_live(page)
        assert page.get_by_test_id("who").inner_text() == "support · support"
        assert page.locator("[data-control]").count() == 0
        assert page.get_by_test_id("stop").count() == 0
        assert page.get_by_test_id("live-settings-form").count() == 0
        page.get_by_test_id("live-settings-summary").filter(has_text="SGBM").wait_for()
        screenshot(page, "dashboard-live-support-phone")
        for view in ("rig", "calibrate", "calibrations", "telemetry", "dives"):
            page.locator(f"nav a[data-view={view}]").click()
            page.get_by_test_id(f"view-{view}").wait_for()
            assert page.locator("[data-control]").count() == 0, view
    finally:
        context.close()


def test_log_out_goes_back_to_the_log_in_and_forgets_the_token(page: Any, base: str) -> None:
    log_in(page, base, "lab", "lab-password")
    page.get_by_test_id("who").wait_for()
    assert page.get_by_test_id("stop").is_visible()  # lab may stop the motors ...
    assert page.get_by_test_id("live-settings-form").count() == 0  # ... not change the pipeline
    page.get_by_test_id("logout").click()
    page.get_by_test_id("login-form").wait_for()
    assert page.evaluate("() => sessionStorage.getItem('vergecal-token')") is None
    page.reload()
    page.get_by_test_id("login-form").wait_for()


def test_the_top_bar_says_stale_without_telemetry_and_offline_without_the_service(
    browser: Any, tmp_path: Path
) -> None:
    """A controller that never answers: stale (the socket is open, nothing comes); then offline.
    The alarm pill says it does not know meanwhile (it recovers: the alarm count test)."""
    settings = app_settings(
        tmp_path, admin_password=ADMIN_PASSWORD, serial=str(tmp_path / "no-such-tty"), live=False
    )
    context = browser.new_context(viewport=DESKTOP)
    page = context.new_page()
    page.set_default_timeout(PATIENCE_MS)
    state = page.get_by_test_id("connection-state")
    try:
        with running_app(settings) as url:
            log_in(page, url, "admin", ADMIN_PASSWORD)
            state.filter(has_text=re.compile(r"^stale: nothing for \d+ s$")).wait_for()
            assert "pill big stale" == state.get_attribute("class")
            alarms = page.get_by_test_id("alarm-count")  # claims nothing it cannot know
            alarms.filter(has_text=re.compile(r"^alarms: unknown \(stale\)$")).wait_for()
            assert alarms.get_attribute("class") == "pill big unknown"  # grey
            page.get_by_test_id("rig-health").filter(has_text="controller fault").wait_for()
            # the live pipeline is off: the stream's close reason is shown
            page.get_by_test_id("live-calibration").filter(has_text="pipeline is off").wait_for()
            assert not page.get_by_test_id("live-settings-form").is_visible()  # nothing to edit
            screenshot(page, "dashboard-stale")
        state.filter(has_text="offline: reconnecting").wait_for()
        assert "pill big offline" == state.get_attribute("class")
        alarms.filter(has_text=re.compile(r"^alarms: unknown \(offline\)$")).wait_for()
    finally:
        context.close()
