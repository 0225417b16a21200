"""The Calibrations view in headless Chromium against the session's app (``conftest.py``).

Each test makes its own versions through the API, on a rig name of its own (the app is shared by
every view's module): lab approves and activates a draft and sees it active, with the confirm step
naming what changes; the diff of two versions shows the range change and the parameter that moved;
a support user sees no control that changes anything and downloads an export, and a format that
cannot hold the calibration shows the server's reason. The list shows the RMS from its one request
(no detail read per row), the detail the slot's activation history, a version has its own address
(``#/calibrations/7``), and only the admin gets the backup download.
"""

from __future__ import annotations

import json
import re
import secrets
from typing import Any

import httpx
import pytest

from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, login
from tests.calib_store.store_docs import stereo_doc
from tests.frontend.browser import PHONE, screenshot
from tests.frontend.pages import log_in

pytestmark = pytest.mark.slow


def _import(base: str, rig: str, doc: dict[str, Any], **fields: str) -> dict[str, Any]:
    """Import ``doc`` as a draft of ``rig`` as lab; the new version object."""
    with httpx.Client(base_url=base, timeout=60) as client:
        headers = login(client, "lab", "lab-password")
        response = client.post(
            "/api/versions/import",
            files={"file": ("calib.json", json.dumps(doc).encode())},
            data={"rig": rig, "verge_steps": "0", **fields},
            headers=headers,
        )
    assert response.status_code == 201, response.text
    return response.json()


def _open_view(page: Any, base: str, user: str, rig: str, count: int) -> None:
    """Log in, open Calibrations and filter on ``rig`` until its ``count`` versions are listed."""
    log_in(page, base, user, f"{user}-password")
    page.get_by_role("link", name="Calibrations").click()
    page.get_by_test_id("view-calibrations").wait_for()
    page.locator("[data-testid=version-filters] input[name=rig]").fill(rig)
    listed = f"{count} version{'' if count == 1 else 's'}"
    page.get_by_test_id("versions-state").filter(has_text=listed).wait_for()
    rows = page.locator("[data-testid=versions-table] tbody tr")
    page.wait_for_function(
        "([rig, n]) => [...document.querySelectorAll('[data-testid=versions-table] tbody tr')]"
        ".filter((r) => r.textContent.includes(rig)).length === n && "
        "document.querySelectorAll('[data-testid=versions-table] tbody tr').length === n",
        arg=[rig, count],
    )
    assert rows.count() == count


def _row(page: Any, version_id: int) -> Any:
    return page.get_by_test_id(f"version-row-{version_id}")


def test_lab_approves_and_activates_a_draft_and_compares_two(page: Any, base: str) -> None:
    rig = f"ui-{secrets.token_hex(3)}"
    a = _import(base, rig, stereo_doc(), notes="tank, 20 views")["id"]
    b = _import(base, rig, stereo_doc(baseline_m=0.2929), parent=str(a), notes="re-shot")["id"]
    one_version = re.compile(r"/api/versions/\d+$")
    reads: list[str] = []
    page.on("request", lambda r: reads.append(r.url) if one_version.search(r.url) else None)
    _open_view(page, base, "lab", rig, 2)
    _row(page, b).wait_for()
    assert _row(page, a).get_by_test_id("version-state").text_content() == "draft"
    _row(page, b).get_by_test_id("version-metric").filter(has_text="0.200 px").wait_for()
    _row(page, a).get_by_test_id("version-metric").filter(has_text="0.200 px").wait_for()
    assert reads == []  # the RMS came with the list: no version read one by one
    assert page.get_by_test_id("backup-panel").count() == 0  # the backup is the admin's

    _row(page, b).click()
    detail = page.get_by_test_id("version-detail")
    detail.get_by_test_id("detail-title").filter(has_text=f"v{b}").wait_for()
    assert "re-shot" in detail.get_by_test_id("detail-notes").inner_text()
    assert detail.get_by_test_id(f"lineage-{a}").is_visible()  # the tree from its parent
    assert "current" in (detail.get_by_test_id(f"lineage-{b}").get_attribute("class") or "")
    assert page.url.endswith(f"#/calibrations/{b}")  # its own address
    detail.get_by_test_id("history-none").wait_for()  # the slot was never activated

    # approve: the confirm step says what changes, then the new state shows
    page.locator("[data-control=version-approve]").click()
    confirm = page.get_by_test_id("confirm-text")
    confirm.wait_for()
    assert confirm.inner_text().startswith(f"approve v{b} (draft → approved)")
    page.locator("[data-control=version-confirm]").click()
    detail.locator(".form-message.done").filter(has_text=f"v{b} is now approved").wait_for()

    # activate: names the slot and that none is active in it yet
    page.locator("[data-control=version-activate]").click()
    confirm.wait_for()
    assert confirm.inner_text() == (
        f"activate v{b} as the air stereo calibration of rig {rig}: none is active now"
    )
    page.locator("[data-control=version-confirm]").click()
    detail.locator(".form-message.done").filter(has_text=f"v{b} is now active").wait_for()
    assert _row(page, b).get_by_test_id("version-state").text_content() == "active"
    assert "is-active" in (_row(page, b).get_attribute("class") or "")
    assert detail.locator(".detail-head .version-state").text_content() == "active"

    # activating the other one names what it replaces (then cancelled: nothing changes)
    _row(page, a).click()
    detail.get_by_test_id("detail-title").filter(has_text=f"v{a}").wait_for()
    page.locator("[data-control=version-activate]").click()
    confirm.wait_for()
    assert confirm.inner_text().endswith(f"replaces v{b}, which retires")
    page.get_by_role("button", name="Cancel").click()
    assert not confirm.is_visible()

    # the diff of the two: the baseline moved, so the range changes by +1 % at 1, 2 and 3 m
    page.get_by_test_id(f"compare-{a}").check()
    page.get_by_test_id(f"compare-{b}").check()
    diff = page.get_by_test_id("version-diff")
    diff.get_by_test_id("diff-range").wait_for()
    ranges = diff.get_by_test_id("diff-range").inner_text()
    assert "1.0 m" in ranges and "3.0 m" in ranges and "+1.00 %" in ranges, ranges
    changed = diff.get_by_test_id("diff-parameters").locator("tr.changed")
    baseline = changed.filter(has_text="baseline_mm").inner_text()
    assert "290.00 mm" in baseline and "+2.900 mm" in baseline, baseline
    assert changed.count() == 2  # baseline and T.x; the unchanged rows follow, dimmed
    screenshot(page, "dashboard-calibrations")
    diff.scroll_into_view_if_needed()
    screenshot(page, "dashboard-calibrations-diff")

    # activate the other one for real (v_b retires), then roll back: v_b returns
    page.locator("[data-control=version-activate]").click()
    confirm.wait_for()
    page.locator("[data-control=version-confirm]").click()
    detail.locator(".form-message.done").filter(has_text=f"v{a} is now active").wait_for()
    assert _row(page, b).get_by_test_id("version-state").text_content() == "retired"
    page.locator("[data-control=version-rollback]").click()
    confirm.wait_for()
    assert confirm.inner_text() == (
        f"roll back the air stereo calibration of rig {rig}: v{a} retires, v{b} returns"
    )
    page.locator("[data-control=version-confirm]").click()
    detail.locator(".form-message.done").filter(has_text=f"v{b} is now active").wait_for()
    _row(page, a).get_by_test_id("version-state").filter(has_text="retired").wait_for()

    # the slot's history, newest first: who activated what, from which
    history = detail.get_by_test_id("history-lines").locator("li")
    history.first.filter(has_text="rolled back").wait_for()
    lines = [re.sub(r"^\S+ \S+ UTC\s*", "", t) for t in history.all_inner_texts()]
    assert lines == [
        f"rolled back to v{b} by lab (v{a} retired)",
        f"v{a} activated by lab (v{b} retired)",
        f"v{b} activated by lab (none was active)",
    ], lines
    assert re.match(r"^\d{4}-\d\d-\d\d \d\d:\d\d UTC", history.first.inner_text())
    detail.get_by_test_id("slot-history").scroll_into_view_if_needed()
    screenshot(page, "dashboard-calibrations-history")

    # import through the form: a new draft of this rig, shown and selected
    form = page.get_by_test_id("import-form")
    document = json.dumps(stereo_doc(fx=1610.0)).encode()
    form.locator("input[name=file]").set_input_files(
        {"name": "tank.json", "mimeType": "application/json", "buffer": document}
    )
    form.locator("input[name=rig]").fill(rig)
    # a verge position of 2.5 steps: the form's own line (not a native tooltip over an old line)
    form.locator("input[name=verge_steps]").fill("2.5")
    form.locator("[data-control=version-import]").click()
    page.get_by_test_id("import-message").filter(has_text="not 2.5").wait_for()
    assert page.get_by_test_id("import-message").inner_text().startswith("verge position: a whole")
    form.locator("input[name=verge_steps]").fill("-2")
    form.locator("[data-control=version-import]").click()
    done = page.get_by_test_id("import-message").filter(has_text="imported as v")
    done.wait_for()
    assert f"(draft, rig {rig})" in done.inner_text()
    detail.get_by_text("-2 steps").wait_for()
    new = int(detail.get_by_test_id("detail-title").inner_text().lstrip("v"))

    # the new draft deleted again (nothing derives from it): gone from the table
    page.locator("[data-control=version-delete]").click()
    confirm.wait_for()
    assert confirm.inner_text().startswith(f"delete draft v{new} of the air stereo calibration")
    page.locator("[data-control=version-confirm]").click()
    detail.filter(has_text=f"draft v{new} deleted").wait_for()
    _row(page, new).wait_for(state="detached")


def test_support_reads_only_and_downloads_an_export(browser: Any, base: str) -> None:
    rig = f"ui-{secrets.token_hex(3)}"
    plain = _import(base, rig, stereo_doc())["id"]
    with_k3 = stereo_doc()
    with_k3["left"]["dist"] = [-0.12, 0.05, 0.0, 0.0, 0.16]
    k3 = _import(base, rig, with_k3, medium="air")["id"]
    context = browser.new_context(viewport=PHONE)
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    try:
        _open_view(page, base, "support", rig, 2)
        _row(page, k3).wait_for()
        # the RMS column is inside the phone's width (it was cut off at 390 px)
        cell = _row(page, k3).get_by_test_id("version-metric").bounding_box()
        assert cell and cell["x"] + cell["width"] <= PHONE["width"], cell
        screenshot(page, "dashboard-calibrations-support-phone")
        _row(page, plain).click()
        detail = page.get_by_test_id("version-detail")
        detail.get_by_test_id("export-opencv").wait_for()
        assert page.locator("[data-control]").count() == 0  # no approve, activate, import ...
        assert page.get_by_test_id("import-form").count() == 0
        with page.expect_download() as info:
            detail.get_by_test_id("export-opencv").click()
        assert info.value.suggested_filename == f"version-{plain}-opencv.yaml"
        detail.get_by_test_id("export-message").filter(has_text="downloaded").wait_for()

        _row(page, k3).click()
        detail.get_by_test_id("detail-title").filter(has_text=f"v{k3}").wait_for()
        detail.get_by_test_id("export-kalibr").click()
        refused = detail.get_by_test_id("export-message").filter(has_text="k3")
        refused.wait_for()
        assert f"version-{k3}-kalibr.yaml" in refused.inner_text()
        assert "error" in (refused.get_attribute("class") or "")
        assert page.locator("[data-control]").count() == 0
        screenshot(page, "dashboard-calibrations-support-phone-export")

        # a version's address opens it, after a reload too; an unknown one says so
        page.goto(f"{base}/#/calibrations/{plain}")
        detail.get_by_test_id("detail-title").filter(has_text=f"v{plain}").wait_for()
        page.reload()
        detail.get_by_test_id("detail-title").filter(has_text=f"v{plain}").wait_for()
        page.goto(f"{base}/#/calibrations/999999")
        detail.filter(has_text="v999999: no calibration version 999999").wait_for()
        assert page.get_by_test_id("backup-panel").count() == 0
    finally:
        context.close()
    assert not errors, f"the page raised: {errors}"


def test_admin_downloads_a_backup(page: Any, base: str) -> None:
    rig = f"ui-{secrets.token_hex(3)}"
    version = _import(base, rig, stereo_doc())["id"]
    log_in(page, base, "admin", ADMIN_PASSWORD)
    page.get_by_test_id("connection-state").wait_for()
    page.goto(f"{base}/#/calibrations/{version}")  # straight to the version
    page.get_by_test_id("detail-title").filter(has_text=f"v{version}").wait_for()
    panel = page.get_by_test_id("backup-panel")
    with page.expect_download(timeout=120_000) as info:
        panel.locator("[data-control=versions-backup]").click()
    name = info.value.suggested_filename
    assert re.fullmatch(r"vergecal-backup-\d{8}T\d{6}Z\.tar\.gz", name), name
    line = panel.get_by_test_id("backup-message").filter(has_text="saved")
    line.wait_for()
    text = line.inner_text()
    assert text.startswith(f"saved {name} (") and " kB: " in text and " blobs)" in text, text
    versions = int(re.search(r"kB: (\d+) versions", text).group(1))  # type: ignore[union-attr]
    assert versions >= 1
    panel.scroll_into_view_if_needed()
    screenshot(page, "dashboard-calibrations-backup")


def test_a_version_with_warnings_says_so_before_it_is_activated(page: Any, base: str) -> None:
    """``metrics.warnings`` (the stereo job's checks; an import carries none, so the detail's
    answer gets two here): amber in the detail, named in the confirm, ⚠ in the list."""
    rig = f"ui-{secrets.token_hex(3)}"
    v = _import(base, rig, stereo_doc())["id"]
    warnings = ["baseline 0.050 m, the rig says 0.290 m", "epipolar RMS 3.10 px (above 1 px)"]

    def add_warnings(route: Any) -> None:
        answer = route.fetch()
        body = answer.json()
        body["metrics"]["warnings"] = warnings
        route.fulfill(response=answer, json=body)

    page.route(re.compile(rf"/api/versions/{v}$"), add_warnings)
    _open_view(page, base, "lab", rig, 1)
    _row(page, v).click()
    detail = page.get_by_test_id("version-detail")
    box = detail.get_by_test_id("detail-warnings")
    box.wait_for()
    assert box.inner_text().startswith(f"⚠ v{v} has 2 warnings")
    assert warnings[0] in box.inner_text()
    page.get_by_test_id(f"warn-mark-{v}").wait_for()
    page.locator("[data-control=version-activate]").click()
    confirm = page.get_by_test_id("confirm-text")
    confirm.wait_for()
    text = confirm.inner_text()
    assert f"v{v} has 2 warnings: {warnings[0]}; {warnings[1]}. Activate anyway?" in text, text
    screenshot(page, "dashboard-calibrations-warnings")
    page.get_by_role("button", name="Cancel").click()
