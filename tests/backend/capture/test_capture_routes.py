"""The issue's story through the real app on a real port: capture a chessboard session from the
simulated rig, finish it into a dataset, run a stereo job on it, activate the draft as a lab
user, and see the live pipeline use the new version. Roles and bad input of the capture routes.

The simulated chessboard target moves to a new pose on every pair (``view_every=1`` in the URL),
so each grab sees the board in a different pose.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from websockets.sync.client import connect

from backend.capture.session import MIN_PAIRS
from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, role_headers
from tests.backend.jobs.jobs_app import HANG_S, wait_job
from tests.backend.service_helpers import app_settings, running_app

pytestmark = pytest.mark.slow

CAMERAS = "sim://?target=chessboard&medium=air&scale=0.5&fps=5&view_every=1"
SESSION = {"board": "9x6", "square_m": 0.034, "medium": "air"}
"""The simulated rig's board (``hw.sim.scenes.Board``): 9x6 inner corners, 34 mm squares."""

KEEP = 6
"""Pairs the story keeps before finishing."""


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """The running app showing the chessboard, a client and a user of each role."""
    settings = app_settings(
        tmp_path_factory.mktemp("capture"),
        admin_password=ADMIN_PASSWORD,
        cameras=CAMERAS,
        medium="air",
    )
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=60) as client:
        yield {"base": base, "client": client, "roles": role_headers(client)}


def _total(coverage: dict[str, Any] | None) -> float:
    assert coverage is not None
    return float(coverage["x"] + coverage["y"] + coverage["size"] + coverage["skew"])


def test_support_may_not_open_grab_finish_or_drop(served: dict[str, Any]) -> None:
    client, support = served["client"], served["roles"]["support"]
    for method, url in (
        ("POST", "/api/capture/sessions"),
        ("POST", "/api/capture/sessions/1/grab"),
        ("POST", "/api/capture/sessions/1/finish"),
        ("POST", "/api/capture/sessions/1/auto"),
        ("DELETE", "/api/capture/sessions/1"),
    ):
        response = client.request(method, url, json=SESSION, headers=support)
        assert response.status_code == 403, (method, url, response.text)
    assert client.get("/api/capture/sessions/1", headers=support).status_code == 404


def test_bad_input_is_answered_clearly(served: dict[str, Any]) -> None:
    client, operator = served["client"], served["roles"]["operator"]
    for bad in ({**SESSION, "board": "9"}, {**SESSION, "square_m": 0}, {**SESSION, "medium": "x"}):
        assert client.post("/api/capture/sessions", json=bad, headers=operator).status_code == 422
    for method, url in (
        ("GET", "/api/capture/sessions/999"),
        ("POST", "/api/capture/sessions/999/grab"),
        ("POST", "/api/capture/sessions/999/finish"),
        ("DELETE", "/api/capture/sessions/999"),
    ):
        response = client.request(method, url, headers=operator)
        assert response.status_code == 404, (method, url, response.text)
        assert response.json()["detail"] == "no capture session 999"
    opened = client.post("/api/capture/sessions", json=SESSION, headers=operator)
    assert opened.status_code == 201, opened.text
    session = opened.json()
    other = client.post("/api/capture/sessions", json=SESSION, headers=operator)
    assert other.status_code == 409 and "one session at a time" in other.json()["detail"]
    early = client.post(f"/api/capture/sessions/{session['id']}/finish", headers=operator)
    assert early.status_code == 409
    assert f"needs at least {MIN_PAIRS}" in early.json()["detail"]
    auto_url = f"/api/capture/sessions/{session['id']}/auto"
    bad_auto: list[dict[str, Any]] = [{}, {"on": "yes"}, {"on": 1}]
    for body in bad_auto:
        assert client.post(auto_url, json=body, headers=operator).status_code == 422
    started = client.post(auto_url, json={"on": True}, headers=operator)
    assert started.status_code == 200 and started.json()["auto"] is True
    stopped = client.post(auto_url, json={"on": False}, headers=operator)
    assert stopped.status_code == 200 and stopped.json()["auto"] is False
    dropped = client.delete(f"/api/capture/sessions/{session['id']}", headers=operator)
    assert dropped.status_code == 200 and dropped.json()["id"] == session["id"]
    gone = client.get(f"/api/capture/sessions/{session['id']}", headers=operator)
    assert gone.status_code == 404


def test_capture_calibrate_activate_and_the_pipeline_switches(served: dict[str, Any]) -> None:
    client, roles = served["client"], served["roles"]
    operator, lab = roles["operator"], roles["lab"]
    opened = client.post("/api/capture/sessions", json=SESSION, headers=operator)
    assert opened.status_code == 201, opened.text
    session = opened.json()
    assert session["pairs"] == 0 and session["coverage"] == {"left": None, "right": None}
    token = operator["Authorization"].removeprefix("Bearer ")
    ws_url = served["base"].replace("http://", "ws://") + f"/api/ws/telemetry?token={token}"
    deadline = time.monotonic() + HANG_S
    while client.get("/api/rig/frames/left.jpg", headers=operator).status_code != 200:
        assert time.monotonic() < deadline, "the simulated cameras never gave a pair"
        time.sleep(0.1)
    grabs: list[dict[str, Any]] = []
    with connect(ws_url) as websocket:
        assert json.loads(websocket.recv(timeout=HANG_S))["type"] == "hello"
        while sum(g["kept"] for g in grabs) < KEEP:
            assert len(grabs) < 4 * KEEP, [g["reason"] for g in grabs]
            response = client.post(f"/api/capture/sessions/{session['id']}/grab", headers=operator)
            assert response.status_code == 200, response.text
            grabs.append(response.json())
        published: list[dict[str, Any]] = []
        while len(published) < len(grabs):
            message = json.loads(websocket.recv(timeout=HANG_S))
            if message["type"] == "capture":
                published.append(message["capture"])
    assert [p["seq"] for p in published] == [g["seq"] for g in grabs]
    seqs = [g["seq"] for g in grabs]
    assert len(set(seqs)) == len(seqs), seqs  # every grab is a newer pair
    kept = [g for g in grabs if g["kept"]]
    for grab in kept:
        assert grab["found"] == {"left": True, "right": True} and grab["reason"] == ""
        assert len(grab["corners"]["left"]) == 54 and len(grab["corners"]["right"]) == 54
    for grab in grabs:
        if not grab["kept"]:
            assert "board is not whole" in grab["reason"]
    totals = [_total(g["coverage"]["left"]) for g in kept]
    assert totals == sorted(totals) and totals[-1] > totals[0], totals
    state = client.get(f"/api/capture/sessions/{session['id']}", headers=roles["support"]).json()
    assert state["pairs"] == KEEP and state["grabs"] == len(grabs)
    assert state["coverage"]["right"] is not None and "low" in state["coverage"]["right"]

    finished = client.post(f"/api/capture/sessions/{session['id']}/finish", headers=operator)
    assert finished.status_code == 201, finished.text
    done = finished.json()
    assert len(done["pairs"]) == KEEP and done["verge_steps"] == 0
    job = client.post(
        "/api/jobs",
        json={"kind": "stereo", "dataset": done["dataset"], **SESSION, "verge_steps": 0},
        headers=operator,
    )
    assert job.status_code == 201, job.text
    ended = wait_job(
        client, operator, job.json()["id"], lambda j: j["state"] in ("finished", "failed"), "ended"
    )
    assert ended["state"] == "finished", ended["error"]
    version_id = ended["result_version_id"]
    draft = client.get(f"/api/versions/{version_id}", headers=lab)
    assert draft.status_code == 200, draft.text
    assert draft.json()["state"] == "draft"

    refused = client.post(f"/api/versions/{version_id}/activate", headers=operator)
    assert refused.status_code == 403
    activated = client.post(f"/api/versions/{version_id}/activate", headers=lab)
    assert activated.status_code == 200, activated.text
    deadline = time.monotonic() + HANG_S
    while True:
        live = client.get("/api/live/status", headers=roles["support"]).json()
        last = live["last"]
        if last is not None and version_id in last["calibration"]["version_ids"]:
            break
        assert time.monotonic() < deadline, f"the pipeline never used version {version_id}: {live}"
        time.sleep(0.1)
    assert last["calibration"]["how"] == "exact" and last["rectified"]
    gone = client.get(f"/api/capture/sessions/{session['id']}", headers=operator)
    assert gone.status_code == 404
