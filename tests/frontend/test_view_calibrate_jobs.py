"""The Calibrate view's other job kinds in headless Chromium against the session's app.

Inputs made here (the app is shared): small simulated renders (the spot target at known
distances in water; two pipe pairs in water) and the simulator's true in-air calibration imported
as lab, on a rig name of this module's own. An operator picks "Distance curve", uploads the spot
pairs through the page, types the distances, runs the job through the page to its plot, and the
plotted RMSE is the version's metric, one plotted point per pair. Spot pairs uploaded through
the API are listed in the curve and underwater forms' pickers among every stored dataset, and
picking them fills the curve's background and distance lines with their pair names. A maris
job (exhaustive search on a coarse grid) started through the API is shown to a support user on a
phone, read-only: the heat map has a cell per evaluated grid cell and its marked minimum is the
version's dK1, dK2. A verged model imported as lab is plotted per parameter against S, its
residual RMS the model's.
"""

from __future__ import annotations

import json
import re
import secrets
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from backend.calibration.verged import fit_verged_parameters
from hw.sim import capture
from tests.backend.auth.auth_helpers import login
from tests.backend.calibration.test_verged import BOARD, CAMERA, TRUE
from tests.backend.jobs.jobs_app import zip_tree
from tests.backend.jobs.test_maris_grid import true_air_doc
from tests.frontend.browser import DESKTOP, PHONE, screenshot
from tests.frontend.pages import log_in, open_view

pytestmark = pytest.mark.slow

JOB_MS = 240_000
"""A job through a loaded 2-core machine: its worker's start alone can take 10 s (a hang guard)."""


@pytest.fixture(scope="module")
def renders(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The spot target at 6 distances plus its background, and 2 pipe pairs, in water."""
    root = tmp_path_factory.mktemp("calibrate_jobs")
    common: dict[str, Any] = {"image_scale": 0.5, "supersample": 1, "medium": "water"}
    capture(root / "spot", seed=5, target="spot", pairs=7, **common)
    capture(root / "pipes", seed=1, target="pipes", pairs=2, **common)
    return {"spot": root / "spot", "pipes": root / "pipes"}


def _version(base: str, version_id: int) -> dict[str, Any]:
    with httpx.Client(base_url=base, timeout=60) as client:
        headers = login(client, "operator", "operator-password")
        response = client.get(f"/api/versions/{version_id}", headers=headers)
    assert response.status_code == 200, response.text
    data: dict[str, Any] = response.json()
    return data


def test_an_operator_runs_a_distance_curve_to_its_plot(
    page: Any, base: str, renders: dict[str, Path]
) -> None:
    truth = json.loads((renders["spot"] / "truth.json").read_text(encoding="utf-8"))
    distances = {v["name"]: v["spot"]["distance_m"] for v in truth["views"] if v["spot"]}
    assert "0001" not in distances and len(distances) == 6
    log_in(page, base, "operator", "operator-password")
    open_view(page, "calibrate")
    page.get_by_test_id("jobs-kind-curve").click()
    form = page.get_by_test_id("jobs-form-curve")
    form.wait_for()
    # a job refused in the page: no dataset yet
    form.locator("[data-control=jobs-run]").click()
    page.get_by_test_id("jobs-form-line").filter(has_text="pick, upload or give").wait_for()

    spot = zip_tree(renders["spot"])
    archive = {"name": "spot.zip", "mimeType": "application/zip", "buffer": spot}
    form.locator("[data-control=jobs-curve-dataset-archive]").set_input_files(archive)
    line = page.get_by_test_id("jobs-curve-dataset-line")
    line.filter(has_text=re.compile(r"stored as dataset \d+: 7 pairs")).wait_for()
    assert form.locator("[data-control=jobs-background]").input_value() == "0001"
    listed = form.locator("[data-control=jobs-distances]").input_value().splitlines()
    assert listed == [f"{name} = " for name in sorted(distances)]  # the pairs, to fill in
    typed = "\n".join(f"{name} = {d!r}" for name, d in distances.items())
    form.locator("[data-control=jobs-distances]").fill(typed)
    form.locator("[data-control=jobs-curve-steps]").fill("0")
    screenshot(page, "dashboard-calibrate-curve-form")
    form.locator("[data-control=jobs-run]").click()
    page.get_by_test_id("jobs-form-line").filter(has_text=re.compile(r"job \d+ queued")).wait_for()
    page.get_by_test_id("jobs-job-line").filter(has_text="(curve)").wait_for()

    saved = page.get_by_test_id("jobs-version")
    saved.wait_for(timeout=JOB_MS)
    match = re.search(
        r"version (\d+) \(distance_curve, water\) saved by job (\d+)", saved.inner_text()
    )
    assert match, saved.inner_text()
    version = _version(base, int(match.group(1)))
    assert version["kind"] == "distance_curve" and version["verge_steps"] == 0
    rmse = version["metrics"]["rmse_percent"]
    mm = version["parameters"]["rmse_m"] * 1000
    shown = page.get_by_test_id("jobs-curve-rmse").inner_text()
    assert shown == f"RMSE {rmse:.2f} % · {mm:.1f} mm", shown
    points = version["parameters"]["points"]
    chart = page.get_by_test_id("jobs-chart-curve")
    assert chart.locator("circle.point").count() == len(points) == 6
    assert chart.locator("circle.point.used").count() == version["parameters"]["points_used"]
    rows = page.locator("[data-testid=jobs-curve-points] tr")
    assert rows.count() == 1 + len(points)
    first = points[0]
    cells = rows.nth(1).locator("td").all_inner_texts()
    assert first["label"] == f"row 1 (left/{cells[0]}.png)"  # the pair's name
    assert float(cells[4].replace("−", "-")) == pytest.approx(first["residual_m"] * 1000, abs=0.051)
    assert float(cells[5].replace("−", "-")) == pytest.approx(first["error_percent"], abs=0.0051)
    page.get_by_test_id("jobs-curve").scroll_into_view_if_needed()
    screenshot(page, "dashboard-calibrate-curve")
    # the job is among the earlier results of its kind, with its version
    page.get_by_test_id(f"jobs-show-{version['id']}").wait_for()


def test_an_operator_picks_any_stored_dataset(
    page: Any, base: str, renders: dict[str, Path]
) -> None:
    name = f"spot-{secrets.token_hex(3)}.zip"
    with httpx.Client(base_url=base, timeout=60) as client:
        operator = login(client, "operator", "operator-password")
        files = {"file": (name, zip_tree(renders["spot"]))}
        response = client.post("/api/jobs/uploads", files=files, headers=operator)
        assert response.status_code == 201, response.text
        dataset = response.json()["dataset"]
        stored = client.get("/api/datasets", params={"limit": 200}, headers=operator).json()
    log_in(page, base, "operator", "operator-password")
    open_view(page, "calibrate")
    page.get_by_test_id("jobs-kind-curve").click()
    form = page.get_by_test_id("jobs-form-curve")
    picker = form.locator("[data-control=jobs-curve-dataset-select]")
    option = picker.locator(f"option[value='{dataset}']")
    option.wait_for(state="attached")
    assert option.inner_text().startswith(f"dataset {dataset} · 7 pairs · upload of {name} by")
    assert picker.locator("option[value]:not([value=''])").count() == len(stored)  # every one
    picker.select_option(str(dataset))
    line = page.get_by_test_id("jobs-curve-dataset-line")
    picked = f"dataset {dataset}: 7 pairs (0001, 0002, 0003, …) · upload of {name} by operator"
    line.filter(has_text=picked).wait_for()
    assert form.locator("[data-control=jobs-background]").input_value() == "0001"
    listed = form.locator("[data-control=jobs-distances]").input_value().splitlines()
    assert listed == [f"{n:04d} = " for n in range(2, 8)]
    screenshot(page, "dashboard-calibrate-curve-picked")
    page.set_viewport_size(PHONE)
    box = picker.bounding_box()
    assert box is not None and box["x"] >= 0 and box["x"] + box["width"] <= PHONE["width"], box
    line.scroll_into_view_if_needed()
    screenshot(page, "dashboard-calibrate-curve-picked-phone")
    page.set_viewport_size(DESKTOP)
    typed = form.locator("[data-control=jobs-curve-dataset-id]")
    typed.fill("999999")
    typed.dispatch_event("change")
    line.filter(has_text="no dataset 999999").wait_for()
    # the underwater form lists the same datasets
    page.get_by_test_id("jobs-kind-underwater").click()
    page.locator("[data-control=jobs-method]").select_option("maris")
    uw = page.locator("[data-control=jobs-uw-dataset-select]")
    uw.locator(f"option[value='{dataset}']").wait_for(state="attached")
    assert uw.locator("option[value]:not([value=''])").count() == len(stored)


def _maris_job(base: str, renders: dict[str, Path]) -> tuple[int, int]:
    """The true air calibration imported as lab, a maris job on the pipes as operator, run to its
    end over the API; (the job's id, its version's id)."""
    truth = json.loads((renders["pipes"] / "truth.json").read_text(encoding="utf-8"))
    doc = true_air_doc(truth)
    rig = f"ui-jobs-{secrets.token_hex(3)}"
    with httpx.Client(base_url=base, timeout=60) as client:
        lab = login(client, "lab", "lab-password")
        operator = login(client, "operator", "operator-password")
        response = client.post(
            "/api/versions/import",
            files={"file": ("true_air.json", json.dumps(doc).encode())},
            data={"rig": rig, "verge_steps": "0"},
            headers=lab,
        )
        assert response.status_code == 201, response.text
        air = response.json()["id"]
        files = {"file": ("pipes.zip", zip_tree(renders["pipes"]))}
        response = client.post("/api/jobs/uploads", files=files, headers=operator)
        assert response.status_code == 201, response.text
        body = {
            "kind": "underwater",
            "air": air,
            "method": "maris",
            "dataset": response.json()["dataset"],
            "search": "exhaustive",
            "dk_step": 0.03,
        }
        response = client.post("/api/jobs", json=body, headers=operator)
        assert response.status_code == 201, response.text
        job = response.json()
        deadline = time.monotonic() + JOB_MS / 1000
        while job["state"] not in ("finished", "failed", "cancelled"):
            assert time.monotonic() < deadline, job
            time.sleep(0.5)
            job = client.get(f"/api/jobs/{job['id']}", headers=operator).json()
    assert job["state"] == "finished", job
    return job["id"], job["result_version_id"]


def test_support_sees_the_maris_heat_map_read_only(
    page: Any, base: str, renders: dict[str, Path]
) -> None:
    job_id, version_id = _maris_job(base, renders)
    details = _version(base, version_id)["parameters"]["underwater"]
    evaluated = sum(v is not None for row in details["grid"]["j_m"] for v in row)
    assert evaluated == 121  # exhaustive over 11 x 11

    page.set_viewport_size(PHONE)
    log_in(page, base, "support", "support-password")
    open_view(page, "calibrate")
    page.get_by_test_id("jobs-kind-underwater").click()
    show = page.get_by_test_id(f"jobs-show-{version_id}")
    assert f"· job {job_id}" in page.locator(".jobs-row", has=show).inner_text()
    show.click()
    heat = page.get_by_test_id("jobs-heatmap")
    heat.wait_for()
    assert page.locator("[data-testid=view-calibrate] [data-control]").count() == 0
    assert page.locator("[data-testid=jobs-kind] [data-control]").count() == 0
    assert page.get_by_test_id("jobs-form-underwater").count() == 0
    assert heat.locator("rect[fill^='#']").count() == evaluated
    marker = page.get_by_test_id("jobs-heat-min")
    assert float(marker.get_attribute("data-dk1")) == details["dk1"]
    assert float(marker.get_attribute("data-dk2")) == details["dk2"]
    text = page.get_by_test_id("jobs-maris-min").inner_text()
    assert f"minimum: dK1 {details['dk1']:.4f}, dK2 {details['dk2']:.4f}" in text, text
    assert f"J {details['j_best_m'] * 1000:.2f} mm" in text, text
    assert "121 of 121 cells evaluated" in text
    page.get_by_test_id("jobs-result").scroll_into_view_if_needed()
    screenshot(page, "dashboard-calibrate-maris-support-phone")
    page.set_viewport_size(DESKTOP)
    page.get_by_test_id("jobs-version").scroll_into_view_if_needed()
    screenshot(page, "dashboard-calibrate-maris")


def _verged_model() -> dict[str, Any]:
    """A verged model fitted to S = -3..0 whose measured parameters are off the quadratic (a
    loose mount): yaw converging 0.19 rad per step, the baseline shrinking."""
    steps = np.array([-3, -2, -1, 0])
    off = np.array([[0.002, 0.0, 0.0, 0.0005, 0.0, 0.0], [-0.002, 0.0003, 0.0, -0.0004, 0.0, 0.0]])
    params = np.stack([TRUE @ np.power(float(s), np.arange(3)) for s in steps])
    params[1] += off[0]
    params[2] += off[1]
    model = fit_verged_parameters(
        [int(s) for s in steps],
        params,
        image_size=(646, 482),
        medium="air",
        board=BOARD,
        left=CAMERA,
        right=CAMERA,
    )
    data: dict[str, Any] = model.to_dict()
    return data


def test_a_verged_models_parameters_are_plotted_against_the_verge_position(
    page: Any, base: str
) -> None:
    doc = _verged_model()
    rig = f"ui-verged-{secrets.token_hex(3)}"
    with httpx.Client(base_url=base, timeout=60) as client:
        response = client.post(
            "/api/versions/import",
            files={"file": ("model.json", json.dumps(doc).encode())},
            data={"rig": rig},
            headers=login(client, "lab", "lab-password"),
        )
    assert response.status_code == 201, response.text
    version_id = response.json()["id"]
    log_in(page, base, "operator", "operator-password")
    open_view(page, "calibrate")
    page.get_by_test_id("jobs-kind-verged").click()
    page.get_by_test_id("jobs-form-verged").wait_for()
    page.get_by_test_id(f"jobs-show-{version_id}").click()
    yaw = page.get_by_test_id("jobs-verged-yaw")
    yaw.wait_for()
    for key in ("yaw", "baseline", "pitch", "roll", "Tx", "Ty", "Tz"):
        chart = page.get_by_test_id(f"jobs-chart-{key}")
        assert chart.locator("circle.point").count() == 4, key
        assert chart.locator("polyline.fit").count() == 1, key
    rms = doc["fit_residual_rms"]
    assert f"residual RMS {rms['yaw_deg']:.4f} °" in yaw.inner_text()
    assert (
        f"residual RMS {rms['Tx_mm']:.3f} mm" in page.get_by_test_id("jobs-verged-Tx").inner_text()
    )
    rows = page.locator("[data-testid=jobs-residuals-yaw] tr")
    assert rows.count() == 5
    residual = doc["fit_residuals"]["yaw_deg"][1]  # S = -2
    cells = rows.nth(2).locator("td").all_inner_texts()
    assert cells[0] == "−2" and float(cells[3].replace("−", "-")) == pytest.approx(
        residual, abs=6e-5
    )
    page.get_by_test_id("jobs-result").scroll_into_view_if_needed()
    screenshot(page, "dashboard-calibrate-verged")
    page.set_viewport_size(PHONE)  # one chart a row, its table under it
    yaw.scroll_into_view_if_needed()
    screenshot(page, "dashboard-calibrate-verged-phone")
    widest = page.evaluate(
        "() => [...document.querySelectorAll('[data-testid=jobs-kind] *')]"
        ".filter((e) => e.getBoundingClientRect().right > 392)"
        ".slice(0, 5).map((e) => `${e.tagName}.${e.className} ${e.getBoundingClientRect().right}`)"
    )
    assert widest == [], widest
    box = page.get_by_test_id("jobs-chart-yaw").bounding_box()
    assert box is not None and 300 < box["width"] <= 390
