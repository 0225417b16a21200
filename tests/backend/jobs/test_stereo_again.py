"""Calibrating again without some views, and the rectified preview, through the real app.

OpenCV's 13 pairs are calibrated once (the first draft); a second stereo job on that draft's
dataset leaves two views out by hand (``exclude_views``) with the first draft as ``parent``:
the new draft records the views left out, derives from the first, and its RMS is its own.
Unknown pair names, too few pairs left and a parent that is no stereo version are refused
before anything is queued. ``GET /api/versions/{id}/rectified`` renders a pair of the version's
dataset rectified by it, for every role, with the corners' row agreement in its headers.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import httpx
import numpy as np
import pytest

from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, role_headers
from tests.backend.jobs.jobs_app import stereo_job, upload, wait_job, zip_folder
from tests.backend.service_helpers import app_settings, running_app

pytestmark = pytest.mark.slow

FINAL = ("finished", "failed", "cancelled")


@pytest.fixture(scope="module")
def served(
    tmp_path_factory: pytest.TempPathFactory, opencv_pairs: Path
) -> Iterator[dict[str, Any]]:
    """The app, a user of each role, and the first draft of OpenCV's 13 pairs."""
    settings = app_settings(
        tmp_path_factory.mktemp("again"), admin_password=ADMIN_PASSWORD, live=False
    )
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=60) as client:
        roles = role_headers(client)
        response = upload(client, roles["operator"], zip_folder(opencv_pairs))
        assert response.status_code == 201, response.text
        dataset = response.json()["dataset"]
        job = stereo_job(client, roles["operator"], dataset, verge_steps=0)
        done = wait_job(
            client, roles["operator"], job["id"], lambda j: j["state"] in FINAL, "an end"
        )
        assert done["state"] == "finished", done
        first = client.get(f"/api/versions/{done['result_version_id']}", headers=roles["lab"])
        yield {"client": client, "roles": roles, "dataset": dataset, "first": first.json()}


def _jobs(served: dict[str, Any]) -> int:
    return len(served["client"].get("/api/jobs", headers=served["roles"]["operator"]).json())


def test_a_stereo_job_again_without_two_views(served: dict[str, Any]) -> None:
    client, operator, first = served["client"], served["roles"]["operator"], served["first"]
    assert first["metrics"]["views_excluded"] == []
    assert {"02", "03"} <= set(first["metrics"]["per_view_rms_px"])
    job = stereo_job(
        client,
        operator,
        first["dataset"],  # the first draft's own dataset: its pairs and corner cache
        verge_steps=0,
        exclude_views=["03", "02", "03"],
        parent=first["id"],
    )
    assert job["inputs"]["exclude_views"] == ["03", "02"] and job["inputs"]["parent"] == first["id"]
    done = wait_job(client, operator, job["id"], lambda j: j["state"] in FINAL, "an end")
    assert done["state"] == "finished", done
    second = client.get(f"/api/versions/{done['result_version_id']}", headers=operator).json()
    assert second["parent"] == first["id"] and second["state"] == "draft"
    assert second["lineage"] == [second["id"], first["id"]]
    metrics = second["metrics"]
    assert metrics["views_excluded"] == ["02", "03"]
    assert not {"02", "03"} & set(metrics["per_view_rms_px"])
    assert metrics["views_used"] == first["metrics"]["views_used"] - 2
    assert second["parameters"]["provenance"]["exclude_views"] == ["02", "03"]
    assert "without 2 view(s) left out by hand (02, 03)" in second["notes"]
    assert metrics["rms_px"] != first["metrics"]["rms_px"]
    assert 0 < metrics["rms_px"] < 0.5
    lineage = client.get(f"/api/versions/{first['id']}/lineage", headers=operator).json()
    assert [v["id"] for v in lineage["descendants"]] == [second["id"]]


def test_a_stereo_job_again_with_k3_held_at_zero(served: dict[str, Any]) -> None:
    client, operator, first = served["client"], served["roles"]["operator"], served["first"]
    assert first["parameters"]["left"]["dist"][4] != 0.0
    assert first["parameters"]["provenance"]["solve"]["fixed_intrinsics"] == []
    assert first["metrics"]["wild_distortion"] == []  # OpenCV's sample: nothing wild
    job = stereo_job(
        client, operator, first["dataset"], verge_steps=0, fix_k3=True, parent=first["id"]
    )
    assert job["inputs"]["fix_k3"] is True
    done = wait_job(client, operator, job["id"], lambda j: j["state"] in FINAL, "an end")
    assert done["state"] == "finished", done
    held = client.get(f"/api/versions/{done['result_version_id']}", headers=operator).json()
    for side in ("left", "right"):
        assert held["parameters"][side]["dist"][4] == 0.0
    assert held["parameters"]["provenance"]["solve"]["fixed_intrinsics"] == ["k3"]
    assert held["notes"].endswith(", k3 held at 0") and held["parent"] == first["id"]
    assert first["metrics"]["rms_px"] <= held["metrics"]["rms_px"] < 0.5
    refused = client.post(
        "/api/jobs",
        json={
            "kind": "stereo",
            "dataset": first["dataset"],
            "board": "9x6",
            "square_m": 0.025,
            "fix_k3": "maybe",
        },
        headers=operator,
    )
    assert refused.status_code == 422 and refused.json()["detail"][0]["loc"][-1] == "fix_k3"


def test_views_to_leave_out_are_checked_before_queueing(served: dict[str, Any]) -> None:
    client, operator = served["client"], served["roles"]["operator"]
    dataset, first = served["dataset"], served["first"]
    before = _jobs(served)
    body = {"kind": "stereo", "dataset": dataset, "board": "9x6", "square_m": 0.025}
    cases = [
        ({"exclude_views": ["02", "nope", "99"]}, "exclude_views", "not pairs of dataset"),
        (
            {"exclude_views": [f"{k:02d}" for k in (1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12)]},
            "exclude_views",
            "leaves 2: a stereo calibration needs 3 or more",
        ),
        ({"parent": 999999}, "parent", "no version 999999"),
        ({"exclude_views": [""]}, "exclude_views", ""),
    ]
    for extra, field, text in cases:
        response = client.post("/api/jobs", json={**body, **extra}, headers=operator)
        assert response.status_code == 422, response.text
        detail = response.json()["detail"]
        assert detail[0]["loc"][0] == "body" and field in detail[0]["loc"], detail
        assert text in detail[0]["msg"], detail
    unknown = client.post(
        "/api/jobs", json={**body, "exclude_views": ["02", "nope", "99"]}, headers=operator
    ).json()["detail"][0]["msg"]
    assert unknown == f"not pairs of dataset {dataset}: 99, nope"
    assert _jobs(served) == before
    assert first["dataset"] != dataset


def test_the_rectified_preview_of_a_version(served: dict[str, Any]) -> None:
    client, roles, first = served["client"], served["roles"], served["first"]
    url = f"/api/versions/{first['id']}/rectified"
    for role in ("support", "operator", "lab", "admin"):
        response = client.get(url, params={"pair": "04"}, headers=roles[role])
        assert response.status_code == 200, (role, response.text)
    assert response.headers["content-type"] == "image/jpeg"
    assert response.headers["x-pair"] == "04" and response.headers["x-pair-count"] == "13"
    image = cv2.imdecode(np.frombuffer(response.content, np.uint8), cv2.IMREAD_COLOR)
    assert image.shape == (480, 1280, 3)
    assert int(response.headers["x-rows-corners"]) == 54
    rms, largest = (
        float(response.headers["x-rows-rms-px"]),
        float(response.headers["x-rows-max-px"]),
    )
    assert 0 < rms < 0.5 and rms <= largest < 1.5, (rms, largest)
    default = client.get(url, headers=roles["support"])
    assert default.status_code == 200 and default.headers["x-pair"] == "01"

    missing = client.get(url, params={"pair": "77"}, headers=roles["support"])
    assert missing.status_code == 404 and "no pair '77'" in missing.json()["detail"]
    assert client.get("/api/versions/999999/rectified", headers=roles["lab"]).status_code == 404
    assert client.get(url).status_code == 401

    exported = client.get(f"/api/versions/{first['id']}/export?format=json", headers=roles["lab"])
    imported = client.post(
        "/api/versions/import",
        files={"file": ("calib.json", exported.content)},
        headers=roles["lab"],
    )
    assert imported.status_code == 201, imported.text
    bare = client.get(f"/api/versions/{imported.json()['id']}/rectified", headers=roles["lab"])
    assert bare.status_code == 409 and "no dataset of image pairs" in bare.json()["detail"]
