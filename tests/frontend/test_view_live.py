"""The Live view's 3D point cloud and click-for-range in headless Chromium against the shared app
(``conftest.py``: the simulated tank in water at quarter size, its true calibration active, the
viewer on a free port), plus an app whose viewer port is taken (the off state).

An operator shows the viser viewer in the page (its own client from the viewer's port: a canvas
draws) and clicks the rectified left image on two objects and the disparity on a third: each
range is near the truth (3 % plus the mount's slop, ``check_against_api``) and matches
``GET /api/live/measure`` for the pixel the page measured; support measures too and sees no
control. Screenshots: ``dashboard-live-cloud``,
``dashboard-live-measure``, ``dashboard-live-measure-support-phone``, ``dashboard-live-viewer-off``.
"""

from __future__ import annotations

import re
import socket
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from backend.live.rectify_stage import scaled_model
from backend.stereo import rectification
from backend.stereo.calib_file import stereo_model_from_dict
from hw.sim import SimRig
from hw.sim.geometry import apply, invert
from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, login, role_headers
from tests.backend.live.helpers import water_doc_from_truth
from tests.backend.service_helpers import app_settings, free_port, running_app
from tests.backend.stereo.test_measure_scene import near_surface_range
from tests.frontend.browser import DESKTOP, PHONE, screenshot
from tests.frontend.pages import PATIENCE_MS, log_in, wait_for_live

pytestmark = pytest.mark.slow

RIG = {"medium": "water", "target": "scene", "image_scale": 0.25}
"""The conftest app's simulated rig (its truth gives the objects' pixels)."""
RIG_SIZE = (323, 241)
"""Its frames (1292x964 at quarter size), pixels."""

RANGE_TEXT = re.compile(r"^(\d+\.\d+) m ± (?:< )?\d+\.\d+ m \(Z \d+\.\d+ m, d \d+\.\d px\)$")


def objects_rectified_pixels() -> dict[str, tuple[tuple[float, float], float]]:
    """Each object of the scene: its true pixel in the rectified left image the page shows (the
    active calibration's rectification, as the server computes it), and the true range there."""
    rig = SimRig(**RIG)
    truth = rig.truth()
    model = scaled_model(stereo_model_from_dict(water_doc_from_truth(truth)), RIG_SIZE)
    T_left_mount = invert(rig.T_cam_mount("left"))
    out = {}
    for obj in truth["objects"]:
        point = apply(T_left_mount, np.array(obj["position_m"])[None])
        raw = rig.project("left", point)
        ((xr, yr),) = rectification(model).rectify_left_points(raw, model)
        out[obj["name"]] = ((float(xr), float(yr)), near_surface_range(obj, point[0]))
    return out


def click_pixel(page: Any, testid: str, pixel: tuple[float, float]) -> None:
    """Click the shown image where its pixel ``pixel`` is drawn (``object-fit: contain``)."""
    image = page.get_by_test_id(testid)
    box = image.bounding_box()
    # Chromium reports 0 x 0 while a new frame's src loads: read it when a frame is shown
    natural = image.evaluate(
        """(img) => new Promise((done) => {
             const poll = () => img.naturalWidth ? done([img.naturalWidth, img.naturalHeight])
                                                 : requestAnimationFrame(poll);
             poll();
           })"""
    )
    scale = min(box["width"] / natural[0], box["height"] / natural[1])
    left = (box["width"] - natural[0] * scale) / 2
    top = (box["height"] - natural[1] * scale) / 2
    x = left + (pixel[0] + 0.5) * scale
    y = top + (pixel[1] + 0.5) * scale
    image.click(position={"x": x, "y": y})


def read_range(page: Any, n: int) -> tuple[float, tuple[float, float], str]:
    """The shown range of reading ``n`` (metres), the pixel the page measured, its frame."""
    current = page.get_by_test_id("live-measure-range")
    page.locator(
        f"[data-testid=live-measure-range][data-n='{n}']:not([data-state=pending])"
    ).wait_for()
    text = current.inner_text()
    match = RANGE_TEXT.match(text)
    assert match, text
    x, y = (float(v) for v in current.get_attribute("data-pixel").split(","))
    return float(match.group(1)), (x, y), current.get_attribute("data-frame")


def check_against_api(
    client: httpx.Client,
    headers: dict[str, str],
    shown_m: float,
    pixel: tuple[float, float],
    truth_m: float,
) -> None:
    """The page's range: the API's for the same rectified pixel (another frame of the static
    scene: within 1 %), and near the truth: 3 % plus what the mount's slop can add.

    The session app is shared: a module that moves its rig (``test_view_rig``) leaves the mount
    with newly drawn slop (up to ``verge_slop_deg`` per camera, ``hw.sim.mount``), which the
    app's exact calibration does not follow, so the range may shift by up to ``Z / B`` times
    the relative yaw (``dZ = Z^2 / B dphi``): 4 % at 1.1 m. The 3 % accuracy without a move is
    ``tests/backend/stereo/test_measure_scene.py``'s."""
    answer = client.get(
        "/api/live/measure",
        params={"x": pixel[0], "y": pixel[1], "frame": "rectified"},
        headers=headers,
    )
    assert answer.status_code == 200, answer.text
    assert shown_m == pytest.approx(answer.json()["range_m"], rel=0.01, abs=0.01)
    rig = SimRig(**RIG).rig
    slop_rad = 2.0 * np.radians(rig.verge_slop_deg)
    allowed = 0.03 + truth_m / rig.baseline_m * slop_rad
    assert abs(shown_m - truth_m) / truth_m < allowed, (shown_m, truth_m, allowed)


def test_an_operator_sees_the_cloud_and_measures_points(page: Any, base: str) -> None:
    truth = objects_rectified_pixels()
    with httpx.Client(base_url=base, timeout=60) as client:
        viewer = client.get("/api/health").json()["viewer"]
        assert viewer["running"], viewer  # conftest's app has a free viewer port
        operator = login(client, "operator", "operator-password")

        log_in(page, base, "operator", "operator-password")
        wait_for_live(page)
        page.evaluate("() => localStorage.removeItem('vergecal.live.viewer')")

        # the 3D view: offered, shown on request, viser's own client from the viewer's port
        panel = page.get_by_test_id("live-viewer")
        page.get_by_test_id("live-viewer-toggle").filter(has_text="Show here").click()
        frame_element = page.get_by_test_id("live-viewer-frame")
        assert frame_element.get_attribute("src") == f"http://127.0.0.1:{viewer['port']}/"
        assert page.get_by_test_id("live-viewer-open").get_attribute("href") == (
            f"http://127.0.0.1:{viewer['port']}/"
        )
        assert panel.get_attribute("data-state") == "shown"
        page.frame_locator("[data-testid=live-viewer-frame]").locator("canvas").first.wait_for()

        # the left strip: the right camera does not see it; said in words
        unseen = {"x": 8.0, "y": 120.0, "frame": "rectified"}
        answer = client.get("/api/live/measure", params=unseen, headers=operator)
        assert answer.status_code == 422 and "no valid disparity" in answer.text, answer.text
        click_pixel(page, "live-left", (unseen["x"], unseen["y"]))
        page.locator(
            "[data-testid=live-measure-range][data-n='1']:not([data-state=pending])"
        ).wait_for()
        refused = page.get_by_test_id("live-measure-range")
        assert refused.get_attribute("data-state") == "refused", refused.inner_text()
        assert refused.inner_text().startswith("No range here: nothing matched"), (
            refused.inner_text()
        )

        # click the rectified left image on two objects, the disparity on a third
        readings = [
            ("bar_left", "live-left"),
            ("pvc_pipe", "live-left"),
            ("cone", "live-disparity"),
        ]
        for n, (name, testid) in enumerate(readings, start=2):
            at, truth_m = truth[name]
            click_pixel(page, testid, at)
            shown_m, pixel, frame = read_range(page, n)
            assert frame == "rectified"
            check_against_api(client, operator, shown_m, pixel, truth_m)
        # a marker per reading on both images (the same rectified frame), the older ones listed,
        # the newest range beside its marker
        for layer in ("live-left-markers", "live-disparity-markers"):
            assert page.get_by_test_id(layer).locator(".marker").count() == 4
        assert page.get_by_test_id("live-measure-log").locator("li").count() == 3
        assert "#4 · disparity" in page.get_by_test_id("live-measure-detail").inner_text()
        label = page.get_by_test_id("live-left-markers").locator(".marker-label").inner_text()
        assert page.get_by_test_id("live-measure-range").inner_text().startswith(label + " ± ")
        # every marker and label whole inside its image, #1 too (clicked 8 px from the left edge);
        # read in one go: the markers are redrawn with each frame
        outside = page.evaluate(
            """() => ['left', 'disparity'].flatMap((name) => {
                const find = (id) => document.querySelector(`[data-testid=${id}]`);
                const img = find(`live-${name}`).getBoundingClientRect();
                const layer = find(`live-${name}-markers`);
                const items = layer.querySelectorAll(".marker, .marker-label");
                return [...items].map((e) => [name, e.textContent, e.getBoundingClientRect()])
                    .filter(([, , b]) => b.left < img.left - 0.5 || b.right > img.right + 0.5
                        || b.top < img.top - 0.5 || b.bottom > img.bottom + 0.5)
                    .map(([n, t, b]) => `${n} ${t}: ${b.left},${b.top} .. ${b.right},${b.bottom}`);
            })"""
        )
        assert outside == [], outside
        page.wait_for_timeout(3000)  # the viewer draws a few clouds
        screenshot(page, "dashboard-live-measure")
        page.get_by_test_id("live-viewer").scroll_into_view_if_needed()
        screenshot(page, "dashboard-live-cloud")

        # the matcher's filters and the cloud in the settings form; a bad value: the server's words
        form = page.get_by_test_id("live-settings-form")
        form.locator("input[name=uniqueness_ratio]").fill("150")
        form.locator("button[type=submit]").click()
        refused = client.put(
            "/api/live/settings", json={"matcher": {"uniqueness_ratio": 150}}, headers=operator
        )
        assert refused.status_code == 422
        server_line = refused.json()["detail"][0]["msg"]
        message = form.locator(".form-message.error")
        message.wait_for()
        assert message.inner_text() == f"matcher: {server_line}"
        form.locator("input[name=uniqueness_ratio]").fill("15")
        form.locator("input[name=speckle_window_px]").fill("50")
        form.locator("input[name=voxel_m]").fill("0.02")
        form.locator("button[type=submit]").click()
        form.locator(".form-message").filter(has_text="applied").wait_for()
        summary = page.get_by_test_id("live-settings-summary").inner_text()
        assert summary.endswith("cloud: voxel 2.0 cm"), summary
        now = client.get("/api/live/settings", headers=operator).json()
        assert (now["matcher"]["uniqueness_ratio"], now["matcher"]["speckle_window_px"]) == (15, 50)
        assert (now["cloud"]["enabled"], now["cloud"]["voxel_m"]) == (True, 0.02)
        back = {"matcher": {"uniqueness_ratio": 10, "speckle_window_px": 100}}
        back_cloud = {"cloud": {"voxel_m": 0.01}}
        restored = client.put("/api/live/settings", json={**back, **back_cloud}, headers=operator)
        assert restored.status_code == 200, restored.text

        # hidden again: no iframe, and remembered for the next visit
        page.get_by_test_id("live-viewer-toggle").click()
        assert page.get_by_test_id("live-viewer-frame").count() == 0
        assert page.evaluate("() => localStorage.getItem('vergecal.live.viewer')") == "hidden"


def test_support_measures_but_changes_nothing(browser: Any, base: str) -> None:
    truth = objects_rectified_pixels()
    context = browser.new_context(viewport=PHONE)
    page = context.new_page()
    page.set_default_timeout(PATIENCE_MS)
    try:
        with httpx.Client(base_url=base, timeout=60) as client:
            support = login(client, "support", "support-password")
            log_in(page, base, "support", "support-password")
            wait_for_live(page)
            at, truth_m = truth["bar_right"]
            click_pixel(page, "live-left", at)
            shown_m, pixel, _ = read_range(page, 1)
            check_against_api(client, support, shown_m, pixel, truth_m)
        assert page.get_by_test_id("view-live").locator("[data-control]").count() == 0
        assert page.get_by_test_id("live-settings-form").count() == 0
        page.get_by_test_id("live-viewer-toggle").wait_for()  # looking is not a change
        page.get_by_test_id("live-measure").scroll_into_view_if_needed()
        screenshot(page, "dashboard-live-measure-support-phone")
    finally:
        context.close()


def test_the_3d_view_says_why_it_is_off(browser: Any, tmp_path: Path) -> None:
    """Another program holds the viewer's port: the page says so with the service's reason."""
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", free_port()))
        taken.listen()
        port = taken.getsockname()[1]
        settings = app_settings(
            tmp_path, admin_password=ADMIN_PASSWORD, viewer_port=port, live=False
        )
        context = browser.new_context(viewport=DESKTOP)
        page = context.new_page()
        page.set_default_timeout(PATIENCE_MS)
        try:
            with running_app(settings) as url, httpx.Client(base_url=url, timeout=60) as client:
                role_headers(client)
                log_in(page, url, "operator", "operator-password")
                state = page.get_by_test_id("live-viewer-state")
                state.filter(has_text="3D view off:").wait_for()
                assert state.inner_text() == (
                    f"3D view off: port {port} on 127.0.0.1 is in use "
                    "(set VERGECAL_VIEWER_PORT to a free port)"
                )
                assert page.get_by_test_id("live-viewer").get_attribute("data-state") == "off"
                assert not page.get_by_test_id("live-viewer-toggle").is_visible()
                assert not page.get_by_test_id("live-viewer-open").is_visible()
                assert page.get_by_test_id("live-viewer-frame").count() == 0
                screenshot(page, "dashboard-live-viewer-off")
        finally:
            context.close()
