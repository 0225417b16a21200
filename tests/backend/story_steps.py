"""Steps of the calibration story through the running app, as an operator and lab staff take them:
wait for the cameras, grab a chessboard session, finish it into a dataset, run a stereo job,
activate its version and wait for the live pipeline to use it.

Shared by the capture tests (``tests/backend/capture/test_capture_routes.py``) and the whole
story (``tests/backend/test_story.py``). Each step asserts what the user would see and returns the
response body. The simulated chessboard moves to a new pose on every pair (``view_every=1``), so
each grab sees the board in a different pose.
"""

from __future__ import annotations

import logging
import time
from typing import Any

import httpx

from tests.backend.jobs.jobs_app import HANG_S, wait_job

log = logging.getLogger(__name__)

CHESSBOARD_CAMERAS = "sim://?target=chessboard&medium=air&scale=0.5&fps=5&view_every=1"
"""The simulated rig showing its chessboard in air, a new pose every pair."""

SESSION = {"board": "9x6", "square_m": 0.034, "medium": "air"}
"""The simulated rig's board (``hw.sim.scenes.Board``): 9x6 inner corners, 34 mm squares."""

KEEP = 6
"""Pairs a story keeps before finishing."""

CORNERS = 9 * 6

Headers = dict[str, str]
Body = dict[str, Any]


def wait_for_cameras(client: httpx.Client, headers: Headers) -> None:
    """Until the newest left image is served (the simulated cameras gave their first pair)."""
    deadline = time.monotonic() + HANG_S
    while client.get("/api/rig/frames/left.jpg", headers=headers).status_code != 200:
        assert time.monotonic() < deadline, "the simulated cameras never gave a pair"
        time.sleep(0.1)


def open_session(client: httpx.Client, operator: Headers) -> Body:
    """``POST /api/capture/sessions`` of the board: a new empty session."""
    opened = client.post("/api/capture/sessions", json=SESSION, headers=operator)
    assert opened.status_code == 201, opened.text
    session: Body = opened.json()
    assert session["pairs"] == 0 and session["coverage"] == {"left": None, "right": None}
    return session


def _total(coverage: Body | None) -> float:
    assert coverage is not None
    return float(coverage["x"] + coverage["y"] + coverage["size"] + coverage["skew"])


def grab_until_kept(
    client: httpx.Client, operator: Headers, session_id: int, keep: int = KEEP
) -> list[Body]:
    """Grab pairs until ``keep`` were kept; every grab's answer, checked as the user reads them.

    A kept grab found all the corners in both images and adds coverage; a refused one says the
    board is not whole in view; every grab is a newer pair than the one before.
    """
    grabs: list[Body] = []
    while sum(g["kept"] for g in grabs) < keep:
        assert len(grabs) < 4 * keep, [g["reason"] for g in grabs]
        response = client.post(f"/api/capture/sessions/{session_id}/grab", headers=operator)
        assert response.status_code == 200, response.text
        grabs.append(response.json())
    seqs = [g["seq"] for g in grabs]
    assert len(set(seqs)) == len(seqs), seqs
    kept = [g for g in grabs if g["kept"]]
    for grab in kept:
        assert grab["found"] == {"left": True, "right": True} and grab["reason"] == ""
        assert len(grab["corners"]["left"]) == len(grab["corners"]["right"]) == CORNERS
    for grab in grabs:
        if not grab["kept"]:
            assert "board is not whole" in grab["reason"]
    totals = [_total(g["coverage"]["left"]) for g in kept]
    assert totals == sorted(totals) and totals[-1] > totals[0], totals
    return grabs


def finish_session(client: httpx.Client, operator: Headers, session_id: int, keep: int) -> Body:
    """``POST .../finish``: the session becomes a pairs dataset of its ``keep`` kept pairs."""
    finished = client.post(f"/api/capture/sessions/{session_id}/finish", headers=operator)
    assert finished.status_code == 201, finished.text
    done: Body = finished.json()
    assert len(done["pairs"]) == keep
    closed = client.get(f"/api/capture/sessions/{session_id}", headers=operator)
    assert closed.status_code == 200, closed.text
    summary = closed.json()
    assert summary["state"] == "finished" and summary["dataset"] == done["dataset"]
    assert summary["verge_steps"] == done["verge_steps"]
    return done


def start_stereo_job(
    client: httpx.Client, operator: Headers, dataset: int, *, verge_steps: int = 0
) -> Body:
    """``POST /api/jobs`` of a stereo calibration of the board on ``dataset``: the queued job."""
    job = client.post(
        "/api/jobs",
        json={"kind": "stereo", "dataset": dataset, **SESSION, "verge_steps": verge_steps},
        headers=operator,
    )
    assert job.status_code == 201, job.text
    queued: Body = job.json()
    return queued


def finished_job(client: httpx.Client, operator: Headers, job_id: int) -> Body:
    """The job once it ended, asserted finished with a result version."""
    ended = wait_job(
        client, operator, job_id, lambda j: j["state"] in ("finished", "failed"), "ended"
    )
    assert ended["state"] == "finished", ended["error"]
    assert ended["result_version_id"] is not None
    return ended


def activate(client: httpx.Client, roles: dict[str, Headers], version_id: int) -> Body:
    """Lab staff approve the draft, then activate it (an operator may do neither: 403)."""
    lab, operator = roles["lab"], roles["operator"]
    draft = client.get(f"/api/versions/{version_id}", headers=lab)
    assert draft.status_code == 200, draft.text
    assert draft.json()["state"] == "draft"
    for action in ("approve", "activate"):
        refused = client.post(f"/api/versions/{version_id}/{action}", headers=operator)
        assert refused.status_code == 403, (action, refused.text)
    approved = client.post(f"/api/versions/{version_id}/approve", headers=lab)
    assert approved.status_code == 200, approved.text
    assert client.get(f"/api/versions/{version_id}", headers=lab).json()["state"] == "approved"
    activated = client.post(f"/api/versions/{version_id}/activate", headers=lab)
    assert activated.status_code == 200, activated.text
    active: Body = client.get(f"/api/versions/{version_id}", headers=lab).json()
    assert active["state"] == "active"
    return active


def wait_pipeline_uses(client: httpx.Client, headers: Headers, version_id: int) -> Body:
    """``GET /api/live/status`` until its last result used ``version_id``; that result's figures.

    The pipeline picks an activation up without a restart; the result is rectified with the
    exact version of its verge position.
    """
    deadline = time.monotonic() + HANG_S
    while True:
        live = client.get("/api/live/status", headers=headers).json()
        last: Body | None = live["last"]
        if last is not None and version_id in last["calibration"]["version_ids"]:
            break
        assert time.monotonic() < deadline, f"the pipeline never used version {version_id}: {live}"
        time.sleep(0.1)
    assert last["calibration"]["how"] == "exact" and last["rectified"]
    return last


class Steps:
    """Times each step of the story and logs it."""

    def __init__(self) -> None:
        self.t0 = self.last = time.monotonic()
        self.times: dict[str, float] = {}

    def done(self, name: str) -> None:
        now = time.monotonic()
        self.times[name] = now - self.last
        self.last = now
        log.info("story step %-28s %6.2f s (%.1f s in)", name, self.times[name], now - self.t0)
