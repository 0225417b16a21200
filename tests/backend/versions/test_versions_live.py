"""An activation over ``/api/versions`` reaches the running live pipeline at once (its
``reload()``), not at its next periodic re-read: the interval is set to an hour first."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
import pytest

from hw.sim import SimRig
from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, login
from tests.backend.live.helpers import water_doc_from_truth
from tests.backend.service_helpers import app_settings, running_app

PATIENCE_S = 120.0
"""How long the pipeline may take to process a pair on a loaded machine (not a speed check)."""


def _poll(
    client: httpx.Client, headers: dict[str, str], done: Callable[[dict[str, Any]], bool]
) -> dict[str, Any]:
    deadline = time.monotonic() + PATIENCE_S
    while True:
        body: dict[str, Any] = client.get("/api/live/status", headers=headers).json()
        if done(body):
            return body
        assert time.monotonic() < deadline, f"the pipeline never got there: {body}"
        time.sleep(0.1)


def _ids(body: dict[str, Any]) -> list[int] | None:
    last = body.get("last")
    return None if last is None else list(last["calibration"]["version_ids"])


def _using(*version_ids: int) -> Callable[[dict[str, Any]], bool]:
    return lambda body: _ids(body) == list(version_ids)


@pytest.mark.slow
def test_activate_rollback_and_retire_reach_the_live_pipeline(tmp_path: Path) -> None:
    settings = app_settings(tmp_path, admin_password=ADMIN_PASSWORD)
    truth = SimRig(medium="water", target="scene", image_scale=0.25).truth()
    doc = json.dumps(water_doc_from_truth(truth)).encode()
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=30) as client:
        admin = login(client, "admin", ADMIN_PASSWORD)
        slow = client.put("/api/live/settings", json={"reload_interval_s": 3600}, headers=admin)
        assert slow.status_code == 200, slow.text
        _poll(client, admin, _using())  # running, with no calibration yet

        ids = []
        for name in ("a.json", "b.json"):
            imported = client.post(
                "/api/versions/import", files={"file": (name, doc)}, headers=admin
            )
            assert imported.status_code == 201, imported.text
            ids.append(imported.json()["id"])
        for version_id in ids:
            response = client.post(f"/api/versions/{version_id}/activate", headers=admin)
            assert response.status_code == 200, response.text
            _poll(client, admin, _using(version_id))
        assert (
            client.post(
                "/api/versions/rollback", json={"rig": "default", "medium": "water"}, headers=admin
            ).json()["version"]["id"]
            == ids[0]
        )
        _poll(client, admin, _using(ids[0]))
        assert client.post(f"/api/versions/{ids[0]}/retire", headers=admin).status_code == 200
        _poll(client, admin, _using())
