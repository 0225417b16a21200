"""The live pipeline in the running service: started with the app, its status over HTTP, and a
newly activated calibration picked up without a restart."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
import pytest

from calib_store import versions
from calib_store.db import Store, open_store
from hw.sim import SimRig
from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, login
from tests.backend.live.helpers import water_doc_from_truth
from tests.backend.service_helpers import app_settings, running_app

PATIENCE_S = 120.0
"""How long to wait for the app to get somewhere (a hang guard, not a limit)."""


def save_active(store: Store, doc: dict[str, Any], verge_steps: int) -> int:
    with store.transaction() as session:
        version = versions.save_version(
            session, "default", "stereo", "water", doc, created_by="lab", verge_steps=verge_steps
        )
        versions.activate(session, version, by="lab", approve=True)
        return version.id


def poll(
    client: httpx.Client, headers: dict[str, str], done: Callable[[dict[str, Any]], bool]
) -> dict[str, Any]:
    deadline = time.monotonic() + PATIENCE_S
    while True:
        response = client.get("/api/live/status", headers=headers)
        assert response.status_code == 200, response.text
        body: dict[str, Any] = response.json()
        if done(body):
            return body
        assert time.monotonic() < deadline, f"the pipeline never got there: {body}"
        time.sleep(0.1)


@pytest.mark.slow
def test_the_pipeline_runs_with_the_app_and_follows_activations(tmp_path: Path) -> None:
    settings = app_settings(tmp_path, admin_password=ADMIN_PASSWORD)
    truth = SimRig(medium="water", target="scene", image_scale=0.25).truth()
    doc = water_doc_from_truth(truth)
    store = open_store(settings.data_dir)
    try:
        first = save_active(store, doc, 0)
        with running_app(settings) as base, httpx.Client(base_url=base, timeout=30) as client:
            assert client.get("/api/live/status").status_code == 401
            headers = login(client, "admin", ADMIN_PASSWORD)
            body = poll(client, headers, lambda b: b["last"] is not None and b["processed"] >= 2)
            last = body["last"]
            assert body["state"] == "running", body
            assert last["rectified"] and last["error"] is None
            assert last["calibration"]["how"] == "exact"
            assert last["calibration"]["version_ids"] == [first]
            assert {"calibration", "rectify", "disparity", "colour", "cloud"} <= set(
                last["stage_ms"]
            )
            assert last["skew_ms"] == 0.0 and last["verge_steps"] == [0, 0]
            assert last["cloud_points"] > 0 and last["search"]["num"] % 16 == 0
            # lab staff activate a calibration made elsewhere: picked up within the interval
            second = save_active(store, doc, 5)
            body = poll(
                client,
                headers,
                lambda b: b["last"]["calibration"]["version_ids"] == [second],
            )
            assert body["last"]["calibration"]["how"] == "other_position"
            assert body["last"]["warnings"] == [
                f"calibration for S=5 used at S=0 (version {second})"
            ]
    finally:
        store.close()


def test_the_status_route_when_the_pipeline_is_off(tmp_path: Path) -> None:
    settings = app_settings(tmp_path, admin_password=ADMIN_PASSWORD, live=False)
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=30) as client:
        headers = login(client, "admin", ADMIN_PASSWORD)
        response = client.get("/api/live/status", headers=headers)
        assert response.status_code == 503
        assert "off" in response.json()["detail"]


@pytest.mark.slow
def test_a_fresh_start_says_no_active_calibration_everywhere(tmp_path: Path) -> None:
    settings = app_settings(tmp_path, admin_password=ADMIN_PASSWORD)  # a new store: no rig yet
    none = "no active calibration: raw images only"
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=30) as client:
        headers = login(client, "admin", ADMIN_PASSWORD)
        body = poll(client, headers, lambda b: b["last"] is not None)
        assert body["last"]["calibration"]["how"] == "none"
        assert body["last"]["warnings"] == [none]
        state = client.get("/api/rig/state", headers=headers).json()
        assert state["calibration"]["how"] == "none", state
        assert none in str(state["calibration"]) and "no rig named" not in str(state)
        measured = client.get("/api/live/measure", params={"x": 10, "y": 10}, headers=headers)
        assert measured.status_code == 409, measured.text
        assert measured.json()["detail"] == f"no calibration in use ({none})"
