"""Capture around moves of the rig, through the real app on a real port (the simulated cameras
render at the steppers' positions, the firmware simulator on its pty): a grab right after a move
keeps only a pair taken after the move ended at the new position, a session holds one verge
position and finishing records it; the auto mode says why it keeps nothing."""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, role_headers
from tests.backend.jobs.jobs_app import HANG_S
from tests.backend.service_helpers import app_settings, running_app
from tests.backend.story_steps import (
    CHESSBOARD_CAMERAS,
    finish_session,
    grab_until_kept,
    open_session,
    wait_for_cameras,
)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """The running app showing the chessboard (a new pose every pair), a client, the roles."""
    settings = app_settings(
        tmp_path_factory.mktemp("moves"),
        admin_password=ADMIN_PASSWORD,
        cameras=CHESSBOARD_CAMERAS,
        medium="air",
        live=False,
    )
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=60) as client:
        roles = role_headers(client)
        wait_for_cameras(client, roles["operator"])
        yield {"client": client, "roles": roles}


def _rig(client: httpx.Client, operator: dict[str, str], path: str, body: Any) -> dict[str, Any]:
    response = client.post("/api/rig/" + path, json=body, headers=operator)
    assert response.status_code == 200, response.text
    answer: dict[str, Any] = response.json()
    assert answer["arrived"] is True, answer
    return answer


def test_grabs_after_moves_keep_only_pairs_at_the_new_position(served: dict[str, Any]) -> None:
    client, operator = served["client"], served["roles"]["operator"]
    _rig(client, operator, "goto", {"axis": "L", "position": -2, "wait_s": 5})
    _rig(client, operator, "goto", {"axis": "R", "position": -2, "wait_s": 5})
    session = open_session(client, operator)
    grabs = grab_until_kept(client, operator, session["id"], keep=2)
    assert all(g["verge_steps"] == [-2, -2] for g in grabs), [g["verge_steps"] for g in grabs]

    _rig(client, operator, "verge", {"steps": 1, "wait_s": 5})  # to S=-1
    url = f"/api/capture/sessions/{session['id']}/grab"
    elsewhere = client.post(url, headers=operator).json()
    assert elsewhere["verge_steps"] == [-1, -1] and not elsewhere["kept"], elsewhere
    assert "at verge position S=-1, the session's pairs are at S=-2" in elsewhere["reason"]

    _rig(client, operator, "goto", {"axis": "L", "position": -2, "wait_s": 5})  # L -2, R -1
    apart = client.post(url, headers=operator).json()
    assert apart["verge_steps"] == [-2, -1] and not apart["kept"], apart
    assert apart["reason"].startswith("the cameras are at different positions (L -2, R -1)")

    _rig(client, operator, "goto", {"axis": "R", "position": -2, "wait_s": 5})  # back at S=-2
    more = [client.post(url, headers=operator).json()]
    while not more[-1]["kept"]:
        assert len(more) < 10, [g["reason"] for g in more]
        more.append(client.post(url, headers=operator).json())
    assert all(g["verge_steps"] == [-2, -2] for g in more), more
    state = client.get(f"/api/capture/sessions/{session['id']}", headers=operator).json()
    assert state["verge_steps"] == -2 and state["pairs"] == 3
    assert {tuple(k["verge_steps"]) for k in state["kept"]} == {(-2, -2)}
    done = finish_session(client, operator, session["id"], 3)
    assert done["verge_steps"] == -2
    _rig(client, operator, "home", {"wait_s": 5})


def test_the_auto_mode_says_why_it_keeps_nothing(served: dict[str, Any]) -> None:
    client, operator = served["client"], served["roles"]["operator"]
    session = open_session(client, operator)
    url = f"/api/capture/sessions/{session['id']}"
    assert client.post(url + "/auto", json={"on": True}, headers=operator).json()["auto"]
    # The board takes a new pose on every pair: never steady, and the status says so (after
    # the pairs from before the last test's home move ended, which it says too).
    board = ("board not steady", "the 9x6 board is not whole", "board steadiness not known")
    reasons: list[str] = []
    deadline = time.monotonic() + HANG_S
    while True:
        state = client.get(url, headers=served["roles"]["support"]).json()
        reasons.append(state["auto_reason"])
        if state["auto_checked"] >= 3 and reasons[-1].startswith(board):
            break
        assert time.monotonic() < deadline, f"no reason about the board: {state}, {reasons}"
        time.sleep(0.1)
    assert state["pairs"] == 0
    assert all(r == "" or r.startswith(board) or "before the move ended" in r for r in reasons)
    assert client.delete(url, headers=operator).status_code == 200
