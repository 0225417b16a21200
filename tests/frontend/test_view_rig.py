"""The Rig view in headless Chromium against the session's app (conftest.py): an operator verges
with the slider (sent on release only, the target shown before), steps each camera, stops a move
and homes; auto-verge answers plainly; an operator sets each axis's soft limits (the slider's range
follows; the server's refusal of limits that leave the target outside shows in one line); support
sees readouts and no control; lab only STOP.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, login
from tests.frontend.apps import chessboard_app
from tests.frontend.browser import PHONE, screenshot
from tests.frontend.pages import PATIENCE_MS, drag_slider_to, log_in, text_of

pytestmark = pytest.mark.slow


@pytest.fixture
def operator_api(base: str) -> Iterator[tuple[httpx.Client, dict[str, str]]]:
    """An HTTP client and an operator's headers, the rig homed first (tests share the app)."""
    with httpx.Client(base_url=base, timeout=60) as client:
        headers = login(client, "operator", "operator-password")
        answer = client.post("/api/rig/home", json={"wait_s": 20}, headers=headers)
        assert answer.status_code == 200, answer.text
        assert answer.json()["arrived"] is True
        yield client, headers


def open_rig(page: Any, base: str, user: str, password: str) -> None:
    log_in(page, base, user, password)
    page.get_by_test_id("who").wait_for()
    page.goto(base + "/#/rig")
    page.get_by_test_id("view-rig").wait_for()
    page.wait_for_function(
        "() => document.querySelector('[data-testid=rig-position-L]')?.textContent !== '–'"
    )


def test_an_operator_verges_with_the_slider_steps_stops_and_homes(
    page: Any, base: str, operator_api: tuple[httpx.Client, dict[str, str]]
) -> None:
    client, headers = operator_api
    sent: list[str] = []
    page.on(
        "request",
        lambda r: (
            sent.append(f"{r.url.split('/api/rig/')[1]} {r.post_data}")
            if "/api/rig/" in r.url and r.method == "POST"
            else None
        ),
    )
    open_rig(page, base, "operator", "operator-password")
    text_of(page, "rig-position-L", "0")
    text_of(page, "rig-position-R", "0")
    text_of(page, "rig-state", "idle")
    assert page.get_by_test_id("rig-convergence").inner_text() == "0.00"
    assert "soft limits" in page.get_by_test_id("rig-limits-L").inner_text()

    # the slider: the target shows while dragged, nothing is sent before the release
    drag_slider_to(page, -2)
    preview = page.get_by_test_id("rig-preview").inner_text()
    assert "target −2 steps · 22.5° converged" in preview and "release" in preview
    page.wait_for_timeout(300)
    assert sent == []
    page.mouse.up()
    text_of(page, "rig-position-L", "−2")
    text_of(page, "rig-position-R", "−2")
    assert sent == ['verge {"steps":-2,"wait_s":0}']
    assert page.get_by_test_id("rig-angle-L").inner_text() == "−11.25"
    assert page.get_by_test_id("rig-angle-R").inner_text() == "−11.25"
    assert page.get_by_test_id("rig-convergence").inner_text() == "22.50"
    assert page.get_by_test_id("rig-verge-steps").inner_text() == "−2"
    assert "accepted" in page.get_by_test_id("rig-message").inner_text()
    text_of(page, "rig-state", "idle")

    # the step buttons, one camera each
    page.get_by_test_id("rig-step-L+").click()
    text_of(page, "rig-position-L", "−1")
    page.get_by_test_id("rig-step-R-").click()
    text_of(page, "rig-position-R", "−3")
    text_of(page, "rig-state", "idle")
    assert page.get_by_test_id("rig-verge-steps").inner_text() == "apart"
    assert page.get_by_test_id("rig-convergence").inner_text() == "22.50"  # -(-1 - 3) x 5.625
    assert "accepted" in page.get_by_test_id("rig-message").inner_text()
    screenshot(page, "dashboard-rig")

    # STOP mid-move: the left camera sent far away, held part of the way
    answer = client.post("/api/rig/goto", json={"axis": "L", "position": 8}, headers=headers)
    assert answer.status_code == 200, answer.text
    page.get_by_test_id("rig-stop").click()
    page.get_by_test_id("rig-message").filter(has_text="motors stopped").wait_for()
    text_of(page, "rig-state", "idle")
    held = int(page.get_by_test_id("rig-position-L").inner_text().replace("−", "-"))
    assert -1 <= held < 8
    assert (
        page.get_by_test_id("rig-target-L").inner_text()
        == page.get_by_test_id("rig-position-L").inner_text()
    )

    # auto-verge: a bad distance is said plainly; with a measured table the answer says where,
    # why and the calibration (only S = 0 has one here: S = -2's rows are left out, said so)
    page.get_by_test_id("rig-distance").fill("abc")
    page.get_by_test_id("rig-auto-verge").click()
    page.get_by_test_id("rig-auto-answer").filter(has_text="metres").wait_for()
    page.get_by_test_id("rig-distance").fill("1.5")
    page.locator(".rig-table-box summary").click()
    page.get_by_test_id("rig-table").fill("0 1.0 1.0\n0 2.0 2.0\n-2 1.0 0.5\n-2 2.0 1.0")
    page.get_by_test_id("rig-auto-verge").click()
    text_of(page, "rig-auto-headline", "verged to 0 steps for 1.5 m")
    answer_text = page.get_by_test_id("rig-auto-answer").inner_text()
    assert "+1.5 % at 1.5 m" in answer_text, answer_text
    assert "(line 1)" in answer_text and "left out −2 steps" in answer_text, answer_text
    calibration = page.get_by_test_id("rig-auto-calibration").inner_text()
    assert calibration == "the pipeline will use: v1 (exact, water)", calibration
    text_of(page, "rig-position-L", "0")
    text_of(page, "rig-position-R", "0")
    assert sent[-1].startswith("auto-verge ")
    page.get_by_test_id("rig-auto-answer").scroll_into_view_if_needed()
    screenshot(page, "dashboard-rig-auto-verge")

    # home, from one step off
    page.get_by_test_id("rig-step-R-").click()
    text_of(page, "rig-position-R", "−1")
    page.get_by_test_id("rig-home").click()
    text_of(page, "rig-position-L", "0")
    text_of(page, "rig-position-R", "0")
    assert "home: accepted" in page.get_by_test_id("rig-message").inner_text()
    text_of(page, "rig-state", "idle")
    page.set_viewport_size(PHONE)
    page.evaluate("window.scrollTo(0, 0)")
    screenshot(page, "dashboard-rig-operator-phone")


def test_an_operator_sets_the_soft_limits_and_the_slider_follows(
    page: Any, base: str, operator_api: tuple[httpx.Client, dict[str, str]]
) -> None:
    client, headers = operator_api
    before = client.get("/api/rig/state", headers=headers).json()["limits"]
    try:
        open_rig(page, base, "operator", "operator-password")
        slider = page.get_by_test_id("rig-slider")
        low, high = before["L"]
        assert page.get_by_test_id("rig-limit-L-min").input_value() == str(low)
        assert page.get_by_test_id("rig-limit-L-max").input_value() == str(high)

        # L to -4 .. 4, then R to -3 .. 5: the slider takes the overlap, -3 .. 4
        page.get_by_test_id("rig-limit-L-min").fill("-4")
        page.get_by_test_id("rig-limit-L-max").fill("4")
        page.get_by_test_id("rig-limits-set-L").click()
        page.get_by_test_id("rig-message").filter(
            has_text="soft limits of L to −4 … +4 steps: accepted"
        ).wait_for()
        text_of(page, "rig-limits-L", "soft limits −4 … +4 steps")
        page.get_by_test_id("rig-limit-R-min").fill("-3")
        page.get_by_test_id("rig-limit-R-max").fill("5")
        page.get_by_test_id("rig-limits-set-R").click()
        text_of(page, "rig-limits-R", "soft limits −3 … +5 steps")
        page.wait_for_function(
            "() => { const s = document.querySelector('[data-testid=rig-slider]');"
            " return s.min === '-3' && s.max === '4'; }"
        )
        state = client.get("/api/rig/state", headers=headers).json()
        assert state["limits"] == {"L": [-4, 4], "R": [-3, 5]}

        # checked in the page: a lower limit above 0 is never sent
        page.get_by_test_id("rig-limit-L-min").fill("2")
        page.get_by_test_id("rig-limits-set-L").click()
        page.get_by_test_id("rig-message").filter(
            has_text="soft limits of L: the lower limit must be 0 or below"
        ).wait_for()
        # refused by the server: L stands at +3, limits of -2 .. 2 would leave it outside
        moved = client.post(
            "/api/rig/goto", json={"axis": "L", "position": 3, "wait_s": 20}, headers=headers
        )
        assert moved.status_code == 200, moved.text
        text_of(page, "rig-position-L", "+3")
        page.get_by_test_id("rig-limit-L-min").fill("-2")
        page.get_by_test_id("rig-limit-L-max").fill("2")
        page.get_by_test_id("rig-limits-set-L").click()
        refused = page.get_by_test_id("rig-message").filter(has_text="outside the new limits")
        refused.wait_for()
        line = refused.inner_text()
        assert line.startswith("soft limits of L to −2 … +2 steps: the L target 3"), line
        assert "error" in (refused.get_attribute("class") or "") and "\n" not in line
        text_of(page, "rig-limits-L", "soft limits −4 … +4 steps")  # unchanged
        # the refused -2 .. 2 is not left in the fields: they show the limits in force again
        assert page.get_by_test_id("rig-limit-L-min").input_value() == "-4"
        assert page.get_by_test_id("rig-limit-L-max").input_value() == "4"
        assert slider.get_attribute("min") == "-3" and slider.get_attribute("max") == "4"
        screenshot(page, "dashboard-rig-limits")
    finally:
        client.post("/api/rig/home", json={"wait_s": 20}, headers=headers)
        for axis in ("L", "R"):
            lo, hi = before[axis]
            restored = client.post(
                "/api/rig/limits",
                json={"axis": axis, "min_steps": lo, "max_steps": hi},
                headers=headers,
            )
            assert restored.status_code == 200, restored.text


def test_support_sees_the_readouts_and_no_control(browser: Any, base: str) -> None:
    context = browser.new_context(viewport=PHONE)
    page = context.new_page()
    page.set_default_timeout(PATIENCE_MS)
    try:
        open_rig(page, base, "support", "support-password")
        text_of(page, "rig-state", "idle")
        assert page.get_by_test_id("rig-convergence").inner_text() != "–"
        assert "calibration in use" in page.get_by_test_id("rig-calibration").inner_text()
        assert page.locator("[data-control]").count() == 0
        assert page.get_by_test_id("rig-slider").count() == 0
        assert page.get_by_test_id("rig-stop").count() == 0
        screenshot(page, "dashboard-rig-support-phone")
    finally:
        context.close()


def test_lab_staff_see_stop_but_cannot_move(page: Any, base: str) -> None:
    open_rig(page, base, "lab", "lab-password")
    page.get_by_test_id("rig-stop").wait_for()
    assert page.get_by_test_id("rig-slider").count() == 0
    assert page.get_by_test_id("rig-home").count() == 0
    assert page.get_by_test_id("rig-distance").count() == 0
    assert page.get_by_test_id("rig-limit-L-min").count() == 0  # limits: operator and admin


HEAT_TO_SHUTDOWN = {"load": 1.0, "time_scale": 200.0}
"""Full load in air: the heat sink heads for 86 C; the service's critical alarm (70 C) sends
SHUTDOWN."""


def test_a_latched_shutdown_is_red_in_the_top_bar_and_disables_the_motion_controls(
    browser: Any, tmp_path_factory: pytest.TempPathFactory
) -> None:
    """An app of its own (the shared one must not latch): the canister heated to SHUTDOWN."""
    with chessboard_app(
        tmp_path_factory.mktemp("shutdown"), live=False, serial="sim?medium=air"
    ) as app:
        client, roles = app["client"], app["roles"]
        heated = client.put("/api/sim/controller", json=HEAT_TO_SHUTDOWN, headers=roles["operator"])
        assert heated.status_code == 200, heated.text
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        try:
            open_rig(page, app["url"], "admin", ADMIN_PASSWORD)
            line = page.get_by_test_id("rig-shutdown")
            line.filter(has_text="SHUTDOWN latched by cpu_critical at ").wait_for(
                timeout=4 * PATIENCE_MS
            )
            assert "restart the service" in line.inner_text()
            assert page.get_by_test_id("rig-state").inner_text() == "SHUT DOWN (latched)"
            for control in ("rig-home", "rig-step-L-", "rig-step-R+", "rig-limits-set-L"):
                assert page.get_by_test_id(control).is_disabled(), control
            assert page.get_by_test_id("rig-stop").is_enabled()  # a stop always goes out
            health = page.get_by_test_id("rig-health").locator("[data-part=controller]")
            health.filter(has_text="controller SHUTDOWN latched").wait_for(timeout=PATIENCE_MS)
            assert health.get_attribute("class") == "bad"
            screenshot(page, "dashboard-rig-shutdown")
        finally:
            page.close()
