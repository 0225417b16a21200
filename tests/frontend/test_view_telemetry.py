"""The Telemetry view in real headless Chromium against the shared app (``conftest.py``).

The charts get new points from the telemetry stream; the thresholds of the rules are drawn; a
humidity alarm made for this test (the built-in simulator's ``rh_pct`` knob) appears in the list
and an operator acknowledges it; a support user sees the alarms but no Acknowledge. Stored history
draws each bucket's min-max as a band; the alarm history (``state=all``) keeps the cleared alarm
with who acknowledged it, and the SHUTDOWNs the service sent are listed.
"""

from __future__ import annotations

import datetime
import re
from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from tests.backend.auth.auth_helpers import login
from tests.frontend.browser import PHONE, screenshot
from tests.frontend.pages import log_in, scroll_to

pytestmark = pytest.mark.slow


def points(page: Any, chart: str) -> int:
    return int(page.get_by_test_id(chart).get_attribute("data-points"))


def bands(page: Any, chart: str) -> int:
    """How many buckets of the chart have a min-max band (0 for live readings)."""
    return int(page.get_by_test_id(chart).get_attribute("data-bands") or 0)


def open_telemetry(page: Any, base: str, user: str) -> None:
    log_in(page, base, user, f"{user}-password")
    page.get_by_test_id("who").wait_for()
    page.goto(base + "/#/telemetry")
    page.get_by_test_id("view-telemetry").wait_for()


@pytest.fixture
def operator(base: str) -> Iterator[tuple[httpx.Client, dict[str, str]]]:
    """An operator's API client; afterwards the humidity is back and this test's rh alarms are
    acknowledged (the app is shared: the next module's top bar must not count them)."""
    with httpx.Client(base_url=base, timeout=60) as client:
        headers = login(client, "operator", "operator-password")
        before = client.get("/api/sim/controller", headers=headers).json()
        try:
            yield client, headers
        finally:
            dry = {"rh_pct": before.get("rh_pct", 35)}
            client.put("/api/sim/controller", headers=headers, json=dry)
            for alarm in client.get("/api/alarms?state=unacknowledged", headers=headers).json():
                if alarm["rule"].startswith("rh_") and alarm["id"] is not None:
                    client.post(f"/api/alarms/{alarm['id']}/acknowledge", headers=headers)


def test_the_charts_update_live_and_support_sees_no_acknowledge(page: Any, base: str) -> None:
    open_telemetry(page, base, "support")
    page.wait_for_function(
        "() => Number(document.querySelector('[data-testid=chart-temperatures]')"
        ".dataset.points) > 0"
    )
    n0 = points(page, "chart-temperatures")
    h0 = points(page, "chart-humidity")
    # TEL comes 5 a second, the chart redraws twice a second: the series grows within seconds
    page.wait_for_function(
        "(n) => Number(document.querySelector('[data-testid=chart-temperatures]').dataset.points)"
        " >= n + 5",
        arg=n0,
        timeout=15_000,
    )
    assert points(page, "chart-humidity") > h0
    readings = page.get_by_test_id("readings")
    readings.filter(has_text=re.compile(r"\d+\.\d °C")).wait_for()
    assert "%RH" in readings.inner_text()
    assert page.get_by_test_id("telemetry-link").inner_text() == "connected"
    # the cpu_warning of the shared app (1 C) is always open: listed, without a button for support
    page.locator("[data-testid=alarm][data-rule=cpu_warning]").wait_for()
    assert page.get_by_test_id("acknowledge").count() == 0
    assert page.locator("[data-control]").count() == 0
    screenshot(page, "dashboard-telemetry-support")

    # history: the last hour from the stored buckets
    page.locator("[data-range='1h']").click()
    page.get_by_test_id("range-status").filter(has_text="history").wait_for()
    assert "buckets" in page.get_by_test_id("range-status").inner_text()
    assert "light bands" in page.get_by_test_id("range-status").inner_text()
    assert points(page, "chart-temperatures") > 0
    assert bands(page, "chart-temperatures") > 0  # each bucket's min-max under its mean
    page.locator("[data-range='custom']").click()
    page.get_by_test_id("range-load").click()
    page.get_by_test_id("range-status").filter(has_text="history").wait_for()
    # the last 3 minutes, in 0.3 s buckets: the bands of a few readings each
    now = datetime.datetime.now()
    local = "%Y-%m-%dT%H:%M"
    page.get_by_test_id("range-from").fill((now - datetime.timedelta(minutes=3)).strftime(local))
    page.get_by_test_id("range-to").fill((now + datetime.timedelta(minutes=1)).strftime(local))
    page.get_by_test_id("range-load").click()
    page.get_by_test_id("range-status").filter(has_text="with readings").wait_for()
    page.wait_for_function(
        "() => Number(document.querySelector('[data-testid=chart-humidity]').dataset.bands) > 0"
    )
    screenshot(page, "dashboard-telemetry-history")
    assert page.get_by_test_id("range-status").filter(has_text="light bands").count() == 1

    # the alarm history: the shared app's cpu_warning, open since the start; the shutdowns
    history = page.get_by_test_id("alarm-history")
    cpu = history.locator("[data-testid=history-alarm][data-rule=cpu_warning]").first
    cpu.filter(has_text="still active").wait_for()
    assert re.match(r"\d\d:\d\d:\d\d", cpu.locator("td").first.inner_text())
    with httpx.Client(base_url=base, timeout=60) as client:
        headers = login(client, "support", "support-password")
        sent = client.get("/api/alarms/shutdowns", headers=headers)
    page.get_by_test_id("shutdowns-status").filter(has_text=re.compile("none|SHUTDOWN")).wait_for()
    assert page.get_by_test_id("shutdown").count() == len(sent.json())
    assert page.locator("[data-control]").count() == 0

    page.set_viewport_size(PHONE)
    page.locator("[data-range='live']").click()
    page.get_by_test_id("range-status").filter(has_text="new readings").wait_for()
    screenshot(page, "dashboard-telemetry-phone")
    page.get_by_test_id("alarm-history").scroll_into_view_if_needed()
    screenshot(page, "dashboard-telemetry-history-phone")


def test_an_alarm_appears_and_an_operator_acknowledges_it(
    page: Any, base: str, operator: tuple[httpx.Client, dict[str, str]]
) -> None:
    client, headers = operator
    open_telemetry(page, base, "operator")
    page.get_by_test_id("alarm-list").wait_for()
    # humid canister: rh_warning (60 %) after two DHT11 readings
    answer = client.put("/api/sim/controller", headers=headers, json={"rh_pct": 65})
    assert answer.status_code == 200, answer.text
    row = page.locator("[data-testid=alarm][data-rule=rh_warning]").filter(has_text="still active")
    row.wait_for(timeout=30_000)
    assert "rule rh_warning" in row.inner_text()
    assert re.search(r"raised \d\d:\d\d:\d\d", row.inner_text())
    page.wait_for_timeout(1500)  # the chart has the humid readings and its 60 % line
    screenshot(page, "dashboard-telemetry")
    row.get_by_test_id("acknowledge").click()
    row.get_by_test_id("acknowledged").filter(has_text="acknowledged by operator").wait_for()
    assert row.get_by_test_id("acknowledge").count() == 0
    scroll_to(row)
    screenshot(page, "dashboard-telemetry-acknowledged")
    # dry again: the alarm clears; acknowledged and cleared, it leaves the list
    client.put("/api/sim/controller", headers=headers, json={"rh_pct": 35})
    gone = page.locator("[data-testid=alarm][data-rule=rh_warning]")
    gone.wait_for(state="detached", timeout=30_000)
    # ... and stays in the history: when it was raised, how long it lasted, who saw it
    past = page.locator("[data-testid=history-alarm][data-rule=rh_warning]").first
    past.filter(has_text="cleared after").wait_for()
    text = past.inner_text()
    assert "✓ operator at" in text and "humidity" in text.lower(), text
    scroll_to(past)
    screenshot(page, "dashboard-telemetry-alarm-history")
    # the last hour's 6 s buckets: the humid spell's rise and fall as bands around the means
    page.locator("[data-range='1h']").click()
    page.get_by_test_id("range-status").filter(has_text="light bands").wait_for()
    page.get_by_test_id("chart-humidity").scroll_into_view_if_needed()
    screenshot(page, "dashboard-telemetry-bands")
