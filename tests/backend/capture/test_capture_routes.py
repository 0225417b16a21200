"""Capture sessions through the real app on a real port: capture a chessboard session from the
simulated rig, finish it into a dataset, run a stereo job on it, activate the draft as a lab
user, and see the live pipeline use the new version (the steps of ``tests/backend/story_steps``;
the whole story with moves and alarms is ``tests/backend/test_story.py``). Roles and bad input of
the capture routes.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from backend.capture.session import MIN_PAIRS
from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, role_headers
from tests.backend.service_helpers import app_settings, running_app
from tests.backend.story_steps import (
    CHESSBOARD_CAMERAS,
    KEEP,
    SESSION,
    activate,
    finish_session,
    finished_job,
    grab_until_kept,
    open_session,
    start_stereo_job,
    wait_for_cameras,
    wait_pipeline_uses,
)
from tests.backend.ws_clients import WsReader, ws_url

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """The running app showing the chessboard, a client and a user of each role."""
    settings = app_settings(
        tmp_path_factory.mktemp("capture"),
        admin_password=ADMIN_PASSWORD,
        cameras=CHESSBOARD_CAMERAS,
        medium="air",
    )
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=60) as client:
        yield {"base": base, "client": client, "roles": role_headers(client)}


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
    assert dropped.json()["state"] == "dropped"
    gone = client.get(f"/api/capture/sessions/{session['id']}", headers=operator)
    assert gone.status_code == 200 and gone.json()["state"] == "dropped"
    for method, url in (("POST", "/grab"), ("POST", "/finish"), ("DELETE", "")):
        again = client.request(
            method, f"/api/capture/sessions/{session['id']}{url}", headers=operator
        )
        assert again.status_code == 409, (method, url, again.text)
        assert (
            again.json()["detail"] == f"capture session {session['id']} is dropped: open a new one"
        )


def test_capture_calibrate_activate_and_the_pipeline_switches(served: dict[str, Any]) -> None:
    client, roles = served["client"], served["roles"]
    operator = roles["operator"]
    session = open_session(client, operator)
    wait_for_cameras(client, operator)
    with WsReader(ws_url(served["base"], "/api/ws/telemetry", operator)) as telemetry:
        telemetry.wait(lambda m: m["type"] == "hello")
        grabs = grab_until_kept(client, operator, session["id"])
        telemetry.wait(lambda m: m["type"] == "capture" and m["capture"]["seq"] == grabs[-1]["seq"])
        published = telemetry.of_type("capture")
    assert [p["capture"]["seq"] for p in published] == [g["seq"] for g in grabs]
    state = client.get(f"/api/capture/sessions/{session['id']}", headers=roles["support"]).json()
    assert state["pairs"] == KEEP and state["grabs"] == len(grabs)
    assert state["coverage"]["right"] is not None and "low" in state["coverage"]["right"]

    done = finish_session(client, operator, session["id"], KEEP)
    assert done["verge_steps"] == 0
    listed = client.get("/api/capture/sessions", headers=roles["support"])
    assert listed.status_code == 200, listed.text
    newest = listed.json()[0]
    assert newest["id"] == session["id"] and newest["state"] == "finished"
    assert newest["dataset"] == done["dataset"] and newest["pairs"] == KEEP
    job = start_stereo_job(client, operator, done["dataset"])
    version_id = finished_job(client, operator, job["id"])["result_version_id"]
    activate(client, roles, version_id)
    wait_pipeline_uses(client, roles["support"], version_id)
