"""Calibration jobs through the real app on 127.0.0.1: upload OpenCV's stereo pairs, run a stereo
job to its draft version (the same RMS as ``vergecal calibrate stereo``), progress over the
WebSocket, cancel a running job, a worker killed from outside, bad archives, roles."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from sqlalchemy import func, select
from websockets.sync.client import connect

from calib_store import blobs, versions
from calib_store.db import Store, open_store
from calib_store.models import Blob, Dataset, Version
from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, role_headers
from tests.backend.jobs.jobs_app import (
    HANG_S,
    stereo_job,
    tar_of,
    upload,
    wait_job,
    zip_folder,
    zip_of,
)
from tests.backend.service_helpers import app_settings, running_app

pytestmark = pytest.mark.slow

UPLOAD_LIMIT = 2 * 2**20
"""The app's upload limit in these tests, bytes (OpenCV's 13 pairs: 0.75 MB)."""


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """The running app, a client, a user of each role, and a reader of its store."""
    settings = app_settings(
        tmp_path_factory.mktemp("jobs"),
        admin_password=ADMIN_PASSWORD,
        jobs_upload_max_bytes=UPLOAD_LIMIT,
        live=False,
    )
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=60) as client:
        store = open_store(settings.data_dir, migrate=False)
        yield {"base": base, "client": client, "roles": role_headers(client), "store": store}
        store.close()


@pytest.fixture(scope="module")
def dataset(served: dict[str, Any], opencv_pairs: Path) -> int:
    """OpenCV's 13 pairs uploaded as a zip (inside one folder); the dataset id."""
    client, operator = served["client"], served["roles"]["operator"]
    response = upload(client, operator, zip_folder(opencv_pairs, prefix="opencv/"))
    assert response.status_code == 201, response.text
    data = response.json()
    assert len(data["pairs"]) == 13 and data["pairs"][0] == "01" and data["pairs"][-1] == "14"
    assert data["layout"] == "side_by_side" and len(data["files"]) == 26
    assert "left01.jpg" in data["files"]
    dataset_id: int = data["dataset"]
    return dataset_id


def _counts(store: Store) -> tuple[int, int, int, int]:
    """(versions, datasets, blob rows, blob files) of the store."""
    with store.sessions() as session:
        rows = [
            session.scalar(select(func.count()).select_from(table)) or 0
            for table in (Version, Dataset, Blob)
        ]
    files = sum(1 for p in store.blobs_dir.rglob("*") if p.is_file())
    return rows[0], rows[1], rows[2], files


def _running_with_pid(job: dict[str, Any]) -> bool:
    return job["state"] != "queued" and (job["worker_pid"] is not None or job["state"] != "running")


def test_a_stereo_job_saves_a_draft_version_like_the_cli(
    served: dict[str, Any], dataset: int, opencv_pairs: Path
) -> None:
    client, operator = served["client"], served["roles"]["operator"]
    token = operator["Authorization"].removeprefix("Bearer ")
    ws_url = served["base"].replace("http://", "ws://") + f"/api/ws/telemetry?token={token}"
    with connect(ws_url) as websocket:
        assert json.loads(websocket.recv(timeout=HANG_S))["type"] == "hello"
        job = stereo_job(client, operator, dataset, medium="air", verge_steps=0)
        assert job["state"] == "queued" and job["created_by"] == "operator"
        updates: list[dict[str, Any]] = []
        while not updates or updates[-1]["state"] not in ("finished", "failed"):
            message = json.loads(websocket.recv(timeout=HANG_S))
            if message["type"] == "job" and message["job"]["id"] == job["id"]:
                updates.append(message["job"])
    assert updates[-1]["state"] == "finished", updates[-1]
    stages = [u["stage"] for u in updates]
    assert any(s.startswith("detect ") for s in stages) and "solve" in stages, stages
    percents = [u["percent"] for u in updates]
    assert percents == sorted(percents) and percents[-1] == 100.0
    assert any(u["eta_s"] is not None and u["eta_s"] > 0 for u in updates)

    done = client.get(f"/api/jobs/{job['id']}", headers=operator).json()
    assert done["state"] == "finished" and done["finished_at"] and done["error"] == ""
    with served["store"].sessions() as session:
        version = versions.get_version(session, done["result_version_id"])
        assert (version.kind, version.state, version.medium) == ("stereo", "draft", "air")
        assert version.method == "chessboard" and version.verge_steps == 0
        assert version.created_by == "operator" and version.rig.name == "default"
        assert version.dataset is not None
        names = blobs.manifest(version.dataset)
        rms = version.metrics["rms_px"]
        views = version.metrics["views_used"]
        assert version.metrics["warnings"] == []  # OpenCV's sample passes every quality check
    assert sum(1 for n in names if n.endswith(".jpg")) == 26
    assert sum(1 for n in names if n.startswith("corners/")) == 26

    cli = subprocess.run(
        [
            sys.executable,
            "-m",
            "backend.cli.main",
            "calibrate",
            "stereo",
            str(opencv_pairs),
            "--board",
            "9x6",
            "--square",
            "0.025",
            "--json",
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    expected = json.loads(cli.stdout)
    assert rms == pytest.approx(expected["rms_px"], abs=1e-9)
    assert rms == pytest.approx(0.217, abs=0.0005)
    assert views == expected["views_used"]

    listed = client.get("/api/jobs", headers=served["roles"]["support"]).json()
    assert job["id"] in [j["id"] for j in listed]
    finished = client.get("/api/jobs?state=finished", headers=operator).json()
    assert all(j["state"] == "finished" for j in finished)
    again = client.post(f"/api/jobs/{job['id']}/cancel", headers=operator)
    assert again.status_code == 409 and "already ended (finished)" in again.json()["detail"]


def test_cancelling_a_running_job_kills_its_worker(served: dict[str, Any], dataset: int) -> None:
    client, operator = served["client"], served["roles"]["operator"]
    before = _counts(served["store"])[0]
    job = stereo_job(client, operator, dataset)
    job = wait_job(client, operator, job["id"], _running_with_pid, "a worker")
    assert job["state"] == "running", job  # the worker needs seconds: it cannot be done yet
    pid = job["worker_pid"]
    os.kill(pid, signal.SIGSTOP)  # frozen: it cannot finish between here and the cancel
    waiting = stereo_job(client, operator, dataset)  # one job at a time (jobs_parallel = 1)
    assert client.get(f"/api/jobs/{waiting['id']}", headers=operator).json()["state"] == "queued"
    response = client.post(f"/api/jobs/{waiting['id']}/cancel", headers=operator)
    assert response.status_code == 200 and response.json()["state"] == "cancelled"
    assert response.json()["worker_pid"] is None  # it never started
    response = client.post(f"/api/jobs/{job['id']}/cancel", headers=operator)
    assert response.status_code == 200, response.text
    assert response.json()["state"] == "cancelled"
    with pytest.raises(ProcessLookupError):  # killed and reaped by the runner
        os.kill(pid, 0)
    job = client.get(f"/api/jobs/{job['id']}", headers=operator).json()
    assert job["state"] == "cancelled" and job["result_version_id"] is None
    assert _counts(served["store"])[0] == before


def test_a_worker_killed_from_outside_fails_its_job(served: dict[str, Any], dataset: int) -> None:
    client, operator = served["client"], served["roles"]["operator"]
    before = _counts(served["store"])[0]
    job = stereo_job(client, operator, dataset)
    job = wait_job(client, operator, job["id"], _running_with_pid, "a worker")
    assert job["state"] == "running", job
    os.kill(job["worker_pid"], signal.SIGKILL)
    job = wait_job(client, operator, job["id"], lambda j: j["state"] != "running", "an end")
    assert job["state"] == "failed", job
    assert job["error"] == "the worker process was killed by SIGKILL before the job finished"
    assert job["result_version_id"] is None and job["finished_at"]
    assert _counts(served["store"])[0] == before


def test_a_job_with_too_few_views_fails_with_a_clear_message(
    served: dict[str, Any], opencv_pairs: Path
) -> None:
    client, operator = served["client"], served["roles"]["operator"]
    response = upload(client, operator, zip_folder(opencv_pairs, only="*0[12].jpg"))
    assert response.status_code == 201, response.text
    assert response.json()["pairs"] == ["01", "02"]
    job = stereo_job(client, operator, response.json()["dataset"])
    job = wait_job(client, operator, job["id"], lambda j: j["state"] == "failed", "failed")
    assert job["error"] == "only 2 pair(s) show the whole board in both cameras, need 3"


def test_bad_archives_are_refused_and_nothing_is_stored(
    served: dict[str, Any], opencv_pairs: Path
) -> None:
    client, operator = served["client"], served["roles"]["operator"]
    jpg = (opencv_pairs / "left01.jpg").read_bytes()
    before = _counts(served["store"])
    cases = {
        "not an archive": (b"just some text, not an archive", 400, "not a zip or tar archive"),
        "traversal": (zip_of({"../left01.jpg": jpg, "right01.jpg": jpg}), 400, "climbs out"),
        "absolute": (tar_of({"/tmp/left01.jpg": jpg, "right01.jpg": jpg}), 400, "absolute"),
        "a link": (tar_of({"left01.jpg": jpg}, symlink="right01.jpg"), 400, "a link or device"),
        "no pairs": (zip_of({"left01.jpg": jpg}), 400, "without a partner of the same name"),
        "no images": (zip_of({"truth.json": b"{}"}), 400, "no image pairs"),
        "empty": (zip_of({}), 400, "holds no images"),
        "not images": (zip_of({"left01.jpg": jpg, "notes.exe": b"x"}), 400, "not an image"),
        "fake image": (zip_of({"left01.jpg": jpg, "right01.jpg": b"text"}), 400, "not one"),
        "too large": (os.urandom(UPLOAD_LIMIT + 10), 413, "more than the limit"),
        "unpacks too large": (
            zip_of({"left01.png": b"\x89PNG" + bytes(UPLOAD_LIMIT)}),
            413,
            "the files hold",
        ),
    }
    for name, (data, status, text) in cases.items():
        response = upload(client, operator, data, name=f"{name}.zip")
        assert response.status_code == status, f"{name}: {response.text}"
        assert text in response.json()["detail"], f"{name}: {response.text}"
    assert _counts(served["store"]) == before


def test_job_requests_are_validated(served: dict[str, Any], dataset: int) -> None:
    client, operator = served["client"], served["roles"]["operator"]
    body = {"kind": "stereo", "dataset": dataset, "board": "9x6", "square_m": 0.025}
    refused = {
        "kind": {**body, "kind": "verged"},
        "board": {**body, "board": "9 by 6"},
        "square": {**body, "square_m": -1},
        "medium": {**body, "medium": "oil"},
        "steps": {**body, "verge_steps": "1"},
    }
    for name, bad in refused.items():
        response = client.post("/api/jobs", json=bad, headers=operator)
        assert response.status_code == 422, f"{name}: {response.text}"
    missing = client.post("/api/jobs", json={**body, "dataset": 9999}, headers=operator)
    assert missing.status_code == 404 and "no dataset 9999" in missing.json()["detail"]
    assert client.get("/api/jobs/9999", headers=operator).status_code == 404
    assert client.post("/api/jobs/9999/cancel", headers=operator).status_code == 404
    assert client.get("/api/jobs?state=lost", headers=operator).status_code == 422


def test_support_may_not_upload_start_or_cancel(
    served: dict[str, Any], dataset: int, opencv_pairs: Path
) -> None:
    client, support = served["client"], served["roles"]["support"]
    before = _counts(served["store"])
    response = upload(client, support, zip_folder(opencv_pairs))
    assert response.status_code == 403 and "support" in response.json()["detail"]
    body = {"kind": "stereo", "dataset": dataset, "board": "9x6", "square_m": 0.025}
    assert client.post("/api/jobs", json=body, headers=support).status_code == 403
    assert client.post("/api/jobs/1/cancel", headers=support).status_code == 403
    assert client.get("/api/jobs", headers=support).status_code == 200
    assert _counts(served["store"]) == before
    admin = served["roles"]["admin"]
    assert client.get("/api/jobs", headers=admin).status_code == 200


def test_a_folder_upload_takes_the_files_of_a_pairs_folder(
    served: dict[str, Any], opencv_pairs: Path
) -> None:
    client, operator = served["client"], served["roles"]["operator"]
    paths = sorted(opencv_pairs.glob("*0[1-3].jpg"))
    folder = [("file", (f"chess/{p.name}", p.read_bytes())) for p in paths]
    response = client.post("/api/jobs/uploads", files=folder, headers=operator)
    assert response.status_code == 201, response.text
    assert response.json()["pairs"] == ["01", "02", "03"]
    assert response.json()["files"][0] == "left01.jpg"
    before = _counts(served["store"])
    climbing = [("file", ("../" + name, data)) for _, (name, data) in folder]
    response = client.post("/api/jobs/uploads", files=climbing, headers=operator)
    assert response.status_code == 400 and "climbs out" in response.json()["detail"]
    unpaired = folder[:-1]
    response = client.post("/api/jobs/uploads", files=unpaired, headers=operator)
    assert response.status_code == 400 and "partner of the same name: left03.jpg" in response.text
    assert _counts(served["store"]) == before


def test_a_stereo_job_on_swapped_cameras_fails_with_the_live_pipelines_refusal(
    served: dict[str, Any], opencv_pairs: Path
) -> None:
    """OpenCV's pairs with left and right swapped (the cameras plugged in the other way round):
    the solve is as good as ever but the right camera sits to the left, which the live pipeline
    refuses, so the job fails with that line instead of saving a draft no one can use."""
    client, operator = served["client"], served["roles"]["operator"]
    files = {}
    for path in sorted(opencv_pairs.glob("*.jpg")):
        other = (
            path.name.replace("left", "RIGHT").replace("right", "left").replace("RIGHT", "right")
        )
        files[f"swapped/{other}"] = path.read_bytes()
    response = upload(client, operator, zip_of(files), "swapped.zip")
    assert response.status_code == 201, response.text
    before = _counts(served["store"])[0]
    job = stereo_job(client, operator, response.json()["dataset"], medium="air")
    done = wait_job(
        client, operator, job["id"], lambda j: j["state"] in ("finished", "failed"), "an end"
    )
    assert done["state"] == "failed", done
    assert done["error"].startswith(
        "the right camera is not to the right of the left one: T = (0.083, "
    ), done["error"]
    assert done["error"].endswith("m (the live pipeline refuses it)")
    assert done["result_version_id"] is None and _counts(served["store"])[0] == before
