"""The Calibrate wizard in headless Chromium: an operator goes from the board's setup through a
chessboard capture and the stereo job to a draft version, sees its rectified preview, marks a
view and calibrates again without it (the second version's RMS beside the first's, its parent the
first); support sees the session read-only.

The shared app's camera shows the water tank (no chessboard), so this module starts its own app
on the simulated rig's chessboard in air (a new board pose every pair, so each grab is a new view).
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from typing import Any

import pytest

from tests.frontend.apps import chessboard_app
from tests.frontend.browser import DESKTOP, PHONE, screenshot
from tests.frontend.pages import log_in

pytestmark = pytest.mark.slow

KEEP = 5


@pytest.fixture(scope="module")
def chess(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """An app of its own whose cameras show the chessboard (the live pipeline off: less CPU)."""
    with chessboard_app(tmp_path_factory.mktemp("calibrate"), live=False) as app:
        yield app


def _step(page: Any, name: str) -> None:
    page.wait_for_function(
        f"() => document.querySelector('[data-testid=view-calibrate]')?.dataset.step === '{name}'"
    )


def test_an_operator_calibrates_a_chessboard_to_a_draft_version(
    page: Any, browser: Any, chess: dict[str, Any]
) -> None:
    base, client, roles = chess["url"], chess["client"], chess["roles"]
    log_in(page, base, "operator", "operator-password")
    page.get_by_test_id("connection-state").wait_for()
    page.goto(base + "/#/calibrate")
    _step(page, "setup")
    page.get_by_test_id("cal-verge").filter(has_text="S = 0 steps").wait_for()
    page.locator("[data-control=cal-board]").fill("9 6")
    page.locator("[data-control=cal-square]").fill("34")
    page.get_by_role("button", name="Start capture").click()
    page.get_by_test_id("cal-setup-line").filter(has_text="COLSxROWS").wait_for()
    page.locator("[data-control=cal-board]").fill("9x6")
    # a square of 0 mm: the form's own line replaces the old one (no native tooltip)
    page.locator("[data-control=cal-square]").fill("0")
    page.get_by_role("button", name="Start capture").click()
    page.get_by_test_id("cal-setup-line").filter(has_text="square size").wait_for()
    assert "COLSxROWS" not in page.get_by_test_id("cal-setup-line").inner_text()
    page.locator("[data-control=cal-square]").fill("34")
    # the cameras show the simulated chessboard: no line on how to start it
    assert page.get_by_test_id("cal-sim-hint").is_hidden()
    screenshot(page, "dashboard-calibrate-setup")
    page.get_by_role("button", name="Start capture").click()

    _step(page, "capture")
    page.wait_for_function(
        "() => document.querySelector('[data-testid=cal-image-left]')?.naturalWidth > 0"
    )
    assert "first pair" in page.get_by_test_id("cal-advice").inner_text()
    assert page.locator("[data-control=cal-finish]").is_disabled()
    grab = page.locator("[data-control=cal-grab]")
    for _ in range(20):
        grab.click()
        page.wait_for_function(
            "() => !document.querySelector('[data-control=cal-grab]').disabled"
            " && !/grabbing/.test(document.querySelector('[data-testid=cal-grab-line]')"
            ".textContent)"
        )
        line = page.get_by_test_id("cal-grab-line").inner_text()
        assert re.match(r"(pair \d+ kept|not kept: )", line), line
        if int(page.get_by_test_id("cal-pairs").inner_text()) >= KEEP:
            break
    assert int(page.get_by_test_id("cal-pairs").inner_text()) >= KEEP
    kept_line = page.get_by_test_id("cal-grab-line").inner_text()
    assert kept_line.startswith("pair "), kept_line
    assert re.search(r"kept: (1 pair|\d+ pairs)$", kept_line), kept_line
    # a hint only for a bar below 80 %, and each such bar has one (they read the same rows)
    page.wait_for_timeout(1600)  # the session's next read
    low = [
        key
        for key in ("x", "y", "size", "skew")
        if min(
            int(page.get_by_test_id(f"cal-cov-{side}-{key}").inner_text().split()[0])
            for side in ("left", "right")
        )
        < 80
    ]
    hints = page.locator("[data-testid=cal-advice] li").all_inner_texts()
    if low:
        assert len(hints) == len(low), (low, hints)
    else:
        assert len(hints) == 1 and hints[0].startswith("coverage is"), hints
    # the last (kept) grab's 54 corners over each image, coverage bars with percentages
    assert page.locator("[data-testid=cal-corners-left] circle").count() == 54
    assert page.locator("[data-testid=cal-corners-right] circle").count() == 54
    assert re.fullmatch(r"\d+ %", page.get_by_test_id("cal-cov-left-x").inner_text())
    assert int(page.get_by_test_id("cal-cov-left-skew").inner_text().split()[0]) > 0
    page.locator("[data-control=cal-auto]").check()
    page.get_by_test_id("cal-grab-line").filter(has_text=re.compile(r"^auto mode on")).wait_for()
    page.locator("[data-control=cal-auto]").uncheck()
    page.get_by_test_id("cal-grab-line").filter(has_text=re.compile(r"^auto mode off$")).wait_for()
    page.evaluate("window.scrollTo(0, 0)")
    screenshot(page, "dashboard-calibrate-capture")

    # support, meanwhile, sees the open session read-only at phone width, with no controls
    other = browser.new_context(viewport=PHONE)
    try:
        watcher = other.new_page()
        log_in(watcher, base, "support", "support-password")
        watcher.get_by_test_id("connection-state").wait_for()
        watcher.goto(base + "/#/calibrate")
        watcher.get_by_test_id("cal-readonly").filter(has_text="pairs kept").wait_for()
        assert watcher.locator("[data-control]").count() == 0
        screenshot(watcher, "dashboard-calibrate-support-phone")
    finally:
        other.close()

    page.locator("[data-control=cal-finish]").click()
    _step(page, "run")
    page.wait_for_function(  # a stage with progress, or done already
        "() => /detect|solve|save/.test(document.querySelector('[data-testid=cal-job-line]')"
        "?.textContent ?? '') || document.querySelector('[data-testid=view-calibrate]')"
        ".dataset.step === 'results'",
        timeout=120_000,
    )
    if page.get_by_test_id("cal-job-line").count():
        screenshot(page, "dashboard-calibrate-run")
    page.wait_for_function(
        "() => document.querySelector('[data-testid=view-calibrate]')?.dataset.step === 'results'",
        timeout=120_000,
    )
    rms = page.get_by_test_id("cal-rms")
    rms.filter(has_text="px").wait_for()
    rms_px = float(rms.inner_text().split()[0])
    assert 0 < rms_px < 2
    assert re.fullmatch(
        r"epipolar \d+\.\d{3} px RMS", page.get_by_test_id("cal-epipolar").inner_text()
    )
    assert page.locator("[data-testid=cal-views] .cal-bar").count() >= 3
    page.get_by_test_id("cal-range").wait_for()
    assert "1 m" in page.get_by_test_id("cal-range").inner_text()
    found = re.search(r"draft version (\d+)", page.get_by_test_id("cal-version").inner_text())
    assert found, page.get_by_test_id("cal-version").inner_text()
    page.evaluate("window.scrollTo(0, 0)")
    screenshot(page, "dashboard-calibrate-results")

    version = client.get(f"/api/versions/{found.group(1)}", headers=roles["operator"]).json()
    assert version["state"] == "draft" and version["kind"] == "stereo"
    assert version["metrics"]["rms_px"] == pytest.approx(rms_px, abs=0.001)
    assert page.get_by_role("link", name="see it in Calibrations").get_attribute("href") == (
        "#/calibrations"
    )
    _preview_loads(page)

    # "hold k3 at 0": checked by itself when the draft's k3 is wild (few views; its warning says so)
    fix_k3 = page.locator("[data-control=cal-fix-k3]")
    wild_k3 = "k3" in version["metrics"]["wild_distortion"]
    assert fix_k3.is_checked() == wild_k3
    # mark a view the solve kept (the rejected ones are marked already) and calibrate again
    again = page.locator("[data-control=cal-again-without]")
    marked = page.locator("[data-testid=cal-views] .cal-view[aria-checked=true]").count()
    name = page.locator(
        "[data-testid=cal-views] .cal-view[aria-checked=false]"
    ).first.get_attribute("data-view")
    view = page.locator(f"[data-testid=cal-views] .cal-view[data-view='{name}']")
    view.click()
    assert view.get_attribute("aria-checked") == "true"
    assert again.inner_text() == f"Calibrate again without {marked + 1} view" + (
        "s" if marked else ""
    ) + (", k3 held at 0" if wild_k3 else "")
    if not wild_k3:
        fix_k3.check()  # held at 0 all the same: the job gets fix_k3 either way
    assert again.inner_text().endswith(", k3 held at 0")
    again.scroll_into_view_if_needed()
    screenshot(page, "dashboard-calibrate-again-choice")
    again.click()
    page.get_by_test_id("cal-rms-before").filter(has_text=f"{rms_px:.3f} px").wait_for(
        timeout=120_000
    )
    second = re.search(r"draft version (\d+)", page.get_by_test_id("cal-version").inner_text())
    assert second and second.group(1) != found.group(1)
    rms2_px = float(page.get_by_test_id("cal-rms").inner_text().split()[0])
    assert 0 < rms2_px < 2
    again_version = client.get(f"/api/versions/{second.group(1)}", headers=roles["lab"]).json()
    assert again_version["parent"] == int(found.group(1))
    assert name in again_version["metrics"]["views_excluded"]
    assert [again_version["parameters"][side]["dist"][4] for side in ("left", "right")] == [0, 0]
    assert fix_k3.is_checked()  # the second draft held it: still checked, "this version held it"
    assert again_version["metrics"]["rms_px"] == pytest.approx(rms2_px, abs=0.001)
    left_out = page.locator(f"[data-testid=cal-views] .cal-view[data-view='{name}']")
    assert left_out.get_attribute("aria-checked") == "true" and "by hand" in left_out.inner_text()
    # the job's warnings (metrics.warnings), when it recorded any, in the amber box above the RMS
    warned = again_version["metrics"].get("warnings") or []
    assert page.get_by_test_id("cal-warnings").count() == (1 if warned else 0)
    if warned:
        box = page.get_by_test_id("cal-warnings").inner_text()
        assert all(w in box for w in warned), (warned, box)
        assert "warn" in (page.get_by_test_id("cal-rms").get_attribute("class") or "")
    # the same views marked again would make the same version: disabled, with the reason
    metrics2 = again_version["metrics"]
    if set(metrics2.get("views_rejected", [])) <= set(metrics2["views_excluded"]):
        assert again.is_disabled()
        assert (
            "already left out these views" in page.get_by_test_id("cal-again-reason").inner_text()
        )
    _preview_loads(page)
    page.locator("[data-control=cal-preview-next]").click()
    _preview_loads(page)
    page.evaluate("window.scrollTo(0, 0)")
    screenshot(page, "dashboard-calibrate-again")
    page.get_by_test_id("cal-preview").scroll_into_view_if_needed()
    screenshot(page, "dashboard-calibrate-preview")
    page.set_viewport_size(PHONE)
    page.get_by_test_id("cal-compare").scroll_into_view_if_needed()
    screenshot(page, "dashboard-calibrate-again-phone")
    page.set_viewport_size(DESKTOP)


def _preview_loads(page: Any) -> None:
    """The rectified preview's image decodes and its line says how well the rows agree."""
    rows = page.get_by_test_id("cal-preview-rows")
    rows.filter(has_text=re.compile(r"rows agree to|not seen whole|preview:")).wait_for(
        timeout=60_000
    )
    text = rows.inner_text()
    found = re.search(r"rows agree to (\d+\.\d+) px", text)
    assert found, text
    assert float(found.group(1)) < 1.0, text
    page.wait_for_function(
        "() => document.querySelector('[data-testid=cal-preview-image]')?.naturalWidth > 600"
    )
