"""The Dives view in headless Chromium against the shared app (``conftest.py``): an operator
starts a dive, writes its log, sees it on the timeline, stops it and downloads its CSV; support
reads the same dive with no control. Screenshots: ``dashboard-dives`` and
``dashboard-dives-support-phone``.
"""

from __future__ import annotations

import re
import uuid
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.backend.auth.auth_helpers import login
from tests.frontend.browser import PHONE, screenshot
from tests.frontend.pages import PATIENCE_MS, log_in

pytestmark = pytest.mark.slow


def _no_running_dive(base: str) -> None:
    """Stop a dive another test left running (the app is shared): this one starts its own."""
    with httpx.Client(base_url=base, timeout=60) as client:
        operator = login(client, "operator", "operator-password")
        running = client.get("/api/dives/current", headers=operator).json()
        if running is not None:
            answer = client.post(f"/api/dives/{running['id']}/stop", headers=operator)
            assert answer.status_code in (200, 409), answer.text


def test_an_operator_runs_a_dive_and_support_reads_it(page: Any, browser: Any, base: str) -> None:
    _no_running_dive(base)
    name = f"Pipe survey {uuid.uuid4().hex[:6]}"
    note = f"cod seen at 2.5 m, {uuid.uuid4().hex[:6]}"

    log_in(page, base, "operator", "operator-password")
    page.get_by_test_id("view-live").wait_for()
    page.locator("nav a[data-view=dives]").click()
    view = page.get_by_test_id("view-dives")
    view.wait_for()
    form = page.get_by_test_id("dive-start-form")
    form.locator("input[name=dive-name]").fill(name)
    form.locator("textarea[name=dive-notes]").fill("two divers, north wall")
    form.locator("select[name=dive-medium]").select_option("water")
    page.locator("[data-control=dive-start]").click()

    page.get_by_test_id("dive-state").filter(has_text="DIVE RUNNING").wait_for()
    assert page.get_by_test_id("dive-name").inner_text() == name
    # the calibration in use: the water calibration the conftest made active, and its event
    page.get_by_test_id("dive-calibration").filter(has_text="active calibrations").wait_for()
    assert re.match(
        r"calibration v\d+ · water: active calibrations stereo #\d+",
        page.get_by_test_id("dive-calibration").inner_text(),
    )
    with httpx.Client(base_url=base, timeout=60) as client:
        operator = login(client, "operator", "operator-password")
        dive = client.get("/api/dives/current", headers=operator).json()
    assert dive["notes"] == f"{name}\ntwo divers, north wall"
    dive_id = dive["id"]
    page.get_by_test_id("dive-duration").filter(has_text=re.compile(r"^[1-9]\d* s$")).wait_for()

    # a note, then a quick sighting with an empty box: both on the timeline with their times
    page.get_by_label("Note").fill(note)
    page.locator("[data-control=dive-note]").click()
    page.get_by_test_id("dive-note-message").filter(
        has_text=re.compile(r"^note added at \d\d:\d\d:\d\d$")
    ).wait_for()
    assert page.get_by_label("Note").input_value() == ""
    timeline = page.get_by_test_id("dive-timeline")
    row = timeline.locator("li[data-kind=note]").filter(has_text=note)
    row.wait_for()
    assert re.match(r"\d\d:\d\d:\d\d", row.locator(".dive-event-time").inner_text())
    assert "operator" in row.inner_text()
    page.locator("[data-control=dive-sighting]").click()
    timeline.locator("li[data-kind=sighting]").wait_for()
    kinds = timeline.locator("li").evaluate_all("(items) => items.map((i) => i.dataset.kind)")
    assert kinds[:2] == ["dive_start", "calibration"] and kinds[-2:] == ["note", "sighting"], kinds
    screenshot(page, "dashboard-dives")

    # stop: a confirm first, then the dive ends and the timeline says so
    page.locator("[data-control=dive-stop]").click()
    page.locator("[data-control=dive-stop-confirm]").wait_for()
    assert page.get_by_test_id("dive-state").inner_text() == "DIVE RUNNING"  # not yet
    page.locator("[data-control=dive-stop-confirm]").click()
    page.get_by_test_id("dive-state").filter(has_text="NO DIVE RUNNING").wait_for()
    page.get_by_test_id("dive-now-message").filter(has_text=f"dive {dive_id} ended").wait_for()
    timeline.locator("li[data-kind=dive_end]").wait_for()
    page.get_by_test_id(f"dive-row-{dive_id}").filter(has_text=re.compile(r"\d+ s")).wait_for()

    # the CSV (fetch with the token, then a blob): it holds the note
    with page.expect_download() as download:
        page.get_by_test_id(f"dive-csv-{dive_id}").click()
    assert download.value.suggested_filename == f"dive-{dive_id}.csv"
    csv = Path(download.value.path()).read_text()
    header = "time_utc,time_s,record,source,channel,value,kind,text,by"
    assert csv.splitlines()[0].startswith(header)
    assert note in csv and "sighting" in csv
    page.get_by_test_id("dive-past-message").filter(has_text=f"dive-{dive_id}.csv saved").wait_for()

    # support, at phone width: the same dive, its timeline, no control, a hint for notes
    context = browser.new_context(viewport=PHONE)
    phone = context.new_page()
    phone.set_default_timeout(PATIENCE_MS)
    try:
        log_in(phone, base, "support", "support-password")
        phone.get_by_test_id("view-live").wait_for()
        phone.locator("nav a[data-view=dives]").click()
        phone.get_by_test_id("view-dives").wait_for()
        phone.get_by_test_id(f"dive-show-{dive_id}").click()
        phone.get_by_test_id("dive-timeline").locator("li[data-kind=note]").filter(
            has_text=note
        ).wait_for()
        assert "operator account" in phone.get_by_test_id("dive-readonly-hint").inner_text()
        assert phone.locator("[data-control]").count() == 0
        assert phone.get_by_test_id("dive-start-form").count() == 0
        screenshot(phone, "dashboard-dives-support-phone")
    finally:
        context.close()
