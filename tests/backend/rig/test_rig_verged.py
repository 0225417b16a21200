"""Auto-verge and the estimated angle with a verged model only (real app, medium air)."""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest

from calib_store import versions
from calib_store.db import open_store
from tests.backend.rig.docs import verged_model_doc
from tests.backend.rig.rig_app import TIMEOUT_S, headers, seed_store
from tests.backend.service_helpers import app_settings, running_app

pytestmark = pytest.mark.slow
POSITIONS = [-6, -5, -4]


def test_auto_verge_into_the_verged_models_range(tmp_path: Path) -> None:
    settings = app_settings(tmp_path, medium="air")
    seed_store(settings.data_dir)  # users, and water versions this air rig must not use
    store = open_store(settings.data_dir)
    with store.transaction() as session:
        model = versions.save_version(
            session,
            "default",
            "verged_model",
            "air",
            verged_model_doc(POSITIONS, medium="air"),
            created_by="test",
            verge_steps=POSITIONS,
        )
        versions.activate(session, model, by="test", approve=True)
        model_id = model.id
    store.close()
    with running_app(settings) as base:
        auth = headers(base, "op")
        url = base + "/api/rig/"
        response = httpx.post(
            url + "auto-verge",
            json={"distance_m": 1.0, "wait_s": 10},
            headers=auth,
            timeout=TIMEOUT_S,
        )
        assert response.status_code == 200, response.text
        body = response.json()
        s = body["verge_steps"]
        assert s in POSITIONS
        assert [c["verge_steps"] for c in body["candidates"]] == POSITIONS
        assert all(c["source"] == f"verged model {model_id}" for c in body["candidates"])
        assert body["calibration"]["how"] == "predicted"
        assert body["calibration"]["key"] == f"v{model_id}@S={s}"
        assert body["not_active"] == []
        state = body["command"]["state"]
        assert state["positions"] == {"L": s, "R": s}
        angles = state["angles"]
        assert angles["estimate_source"] == f"predicted (v{model_id}@S={s})"
        # the model's yaw at S follows the fitted (slop-laden) calibrations: within 0.25 degrees
        assert angles["estimated_convergence_deg"] == pytest.approx(
            angles["commanded_convergence_deg"], abs=0.25
        )
        # outside the model's range (the soft limits allow it): no estimate, flagged
        home = httpx.post(url + "home", json={"wait_s": 10}, headers=auth, timeout=TIMEOUT_S)
        assert home.json()["state"]["calibration"]["how"] == "none"
        assert home.json()["state"]["angles"]["estimated_convergence_deg"] is None
