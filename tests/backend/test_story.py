"""The issue's "must show" story in one test, through the real app on a real port on 127.0.0.1.

The simulated rig shows its chessboard; the canister controller is the firmware simulator on a
pty of its own (``tests.backend.monitor.monitor_app.canister``, reached through real pyserial as
a real port would be), so the test can load the canister's computer to heat it. In order, as the
users would: the admin creates an operator, a support and a lab user; support watches the
telemetry and live WebSockets; the operator verges the rig and homes it, captures a chessboard
session, finishes it and runs a stereo job (progress on the WebSocket); lab staff approve and
activate the draft and the live pipeline switches to it; the canister heats until the CPU
warning is raised and pushed, the operator acknowledges it (support may not), the canister
cools and the alarm clears.

Each step's time is logged (``--log-cli-level=INFO`` shows them).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from pathlib import Path

import httpx
import pytest

from backend.rig.angles import convergence_deg
from hw.serial.pty_server import PtyServer
from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, role_headers
from tests.backend.monitor.monitor_app import alarm_change, canister, poll
from tests.backend.service_helpers import app_settings, running_app
from tests.backend.story_steps import (
    CHESSBOARD_CAMERAS,
    KEEP,
    Steps,
    activate,
    finish_session,
    finished_job,
    grab_until_kept,
    open_session,
    start_stereo_job,
    wait_for_cameras,
    wait_pipeline_uses,
)
from tests.backend.ws_clients import Message, WsReader, ws_url

pytestmark = pytest.mark.slow

log = logging.getLogger(__name__)

TIME_SCALE = 200.0
"""Canister physics time per second: the CPU heat sink's 600 s time constant in air takes 3 s."""

HEAT_LOAD = 0.6
"""Compute load that heats the CPU heat sink in air toward 22 + 0.99 x (10 + 55 x 0.6) = 64.6 C:
over the 60 C warning, well under the 70 C critical alarm (``hw.serial.sim_physics``)."""

VERGE = -2
"""The verge move of the story, steps (converging)."""

PATIENCE_S = 120.0
"""How long a step may take before the test gives up (a hang guard, not a performance limit)."""


def frame(match: Callable[[Message], bool]) -> Callable[[Message], bool]:
    """A live WebSocket frame header that matches."""
    return lambda m: m["type"] == "frame" and match(m)


def test_the_must_show_story(tmp_path: Path) -> None:
    steps = Steps()
    with canister(tmp_path, medium="air", time_scale=TIME_SCALE) as server:
        settings = app_settings(
            tmp_path,
            admin_password=ADMIN_PASSWORD,
            cameras=CHESSBOARD_CAMERAS,
            medium="air",
            serial=server.device_path,
        )
        with running_app(settings) as base, httpx.Client(base_url=base, timeout=60) as client:
            steps.done("start the app")
            roles = role_headers(client)
            operator, support = roles["operator"], roles["support"]
            refused = client.post(
                "/api/users",
                json={"name": "x", "role": "admin", "password": "long enough pw"},
                headers=operator,
            )
            assert refused.status_code == 403
            steps.done("users and log-ins")
            telemetry = WsReader(ws_url(base, "/api/ws/telemetry", support))
            live = WsReader(ws_url(base, "/api/ws/live", support, images="left", quality=10))
            try:
                _story(client, base, roles, telemetry, live, server, steps)
            finally:
                telemetry.close()
                live.close()
            health = poll(lambda: client.get("/api/health").json(), lambda h: h["status"] == "ok")
            assert health["parts"]["cameras"]["ok"] and health["parts"]["controller"]["ok"]
    log.info("story total %.1f s", time.monotonic() - steps.t0)


def _story(
    client: httpx.Client,
    base: str,
    roles: dict[str, dict[str, str]],
    telemetry: WsReader,
    live: WsReader,
    server: PtyServer,
    steps: Steps,
) -> None:
    operator, support, lab = roles["operator"], roles["support"], roles["lab"]
    hello = telemetry.wait(lambda m: m["type"] == "hello")
    assert hello["user"] == "support" and hello["alarms"] == []
    assert live.wait(lambda m: m["type"] == "hello")["options"]["images"] == ["left"]
    telemetry.wait(lambda m: m["type"] == "sample", PATIENCE_S)
    live.wait(frame(lambda m: m["verge_steps"] == [0, 0]), PATIENCE_S)
    steps.done("both WebSockets stream")

    # -- move: the operator verges the rig; the state and the cameras follow -----------------
    assert client.post("/api/rig/verge", json={"steps": VERGE}, headers=support).status_code == 403
    moved = client.post("/api/rig/verge", json={"steps": VERGE, "wait_s": 10}, headers=operator)
    assert moved.status_code == 200, moved.text
    state = moved.json()["state"]
    assert moved.json()["arrived"] and state["positions"] == {"L": VERGE, "R": VERGE}
    angles = state["angles"]
    assert angles["commanded_deg"] == {"L": VERGE * 5.625, "R": VERGE * 5.625}
    assert angles["commanded_convergence_deg"] == pytest.approx(-2 * VERGE * 5.625)
    assert angles["estimated_convergence_deg"] is None  # no calibration yet
    telemetry.wait(lambda m: m["type"] == "sample" and m["sample"]["steps"] == [VERGE, VERGE])
    live.wait(frame(lambda m: m["verge_steps"] == [VERGE, VERGE]), PATIENCE_S)
    homed = client.post("/api/rig/home", json={"wait_s": 10}, headers=operator)
    assert homed.status_code == 200 and homed.json()["state"]["positions"] == {"L": 0, "R": 0}
    assert homed.json()["state"]["angles"]["commanded_convergence_deg"] == 0.0
    mark = live.mark()
    live.wait(frame(lambda m: m["verge_steps"] == [0, 0]), PATIENCE_S, after=mark)
    steps.done("verge and home")

    # -- capture a chessboard session, finish it ---------------------------------------------
    session = open_session(client, operator)
    wait_for_cameras(client, operator)
    grabs = grab_until_kept(client, operator, session["id"])
    last_seq = grabs[-1]["seq"]
    telemetry.wait(lambda m: m["type"] == "capture" and m["capture"]["seq"] == last_seq)
    assert [m["capture"]["seq"] for m in telemetry.of_type("capture")] == [g["seq"] for g in grabs]
    done = finish_session(client, operator, session["id"], KEEP)
    assert done["verge_steps"] == 0
    steps.done(f"capture ({len(grabs)} grabs)")

    # -- a stereo job, its progress on the WebSocket -----------------------------------------
    job = start_stereo_job(client, operator, done["dataset"])
    ended_live = telemetry.wait(
        lambda m: (
            m["type"] == "job"
            and m["job"]["id"] == job["id"]
            and m["job"]["state"] in ("finished", "failed")
        ),
        PATIENCE_S,
    )["job"]
    assert ended_live["state"] == "finished", ended_live["error"]
    ended = finished_job(client, operator, job["id"])
    progress = [m["job"] for m in telemetry.of_type("job") if m["job"]["id"] == job["id"]]
    running = [p for p in progress if p["state"] == "running"]
    assert running, progress
    percents = [p["percent"] for p in running]
    assert percents == sorted(percents) and len({p["stage"] for p in running}) >= 2, running
    version_id = ended["result_version_id"]
    assert ended_live["result_version_id"] == version_id
    steps.done(f"stereo job ({len(progress)} updates)")

    # -- lab staff activate it; the live pipeline switches -----------------------------------
    activate(client, roles, version_id)
    last = wait_pipeline_uses(client, support, version_id)
    assert last["verge_steps"] == [0, 0]
    header = live.wait(frame(lambda m: version_id in m["calibration"]["version_ids"]), PATIENCE_S)
    assert header["rectified"] and header["calibration"]["how"] == "exact"
    rig = client.get("/api/rig/state", headers=support).json()
    assert rig["calibration"]["version_ids"] == [version_id]
    assert rig["angles"]["estimate_source"] == f"exact (v{version_id})"
    # The estimate is the yaw of the activated version's own R. Six half-size views fix the
    # principal points only to about 15-20 px (cx std in the metrics), which moves that yaw by
    # up to about 2.5 degrees between runs, so "near parallel" is a loose bound here.
    parameters = client.get(f"/api/versions/{version_id}", headers=support).json()["parameters"]
    estimate = rig["angles"]["estimated_convergence_deg"]
    assert estimate == pytest.approx(convergence_deg(parameters["R"]), abs=1e-9)
    assert abs(estimate) < 5.0  # near parallel at S=0 (true: within the 0.3 degree slop)
    steps.done("activate and switch")

    # -- heat the canister: the CPU warning, acknowledged, cleared ---------------------------
    mark = telemetry.mark()
    server.sim.load = HEAT_LOAD
    raised = telemetry.wait(alarm_change("raised", "cpu_warning"), PATIENCE_S, after=mark)
    alarm = raised["alarm"]
    assert alarm["level"] == "warning" and alarm["value"] >= 60.0
    active = client.get("/api/alarms", headers=operator).json()
    assert [a["id"] for a in active if a["rule"] == "cpu_warning"] == [alarm["id"]]
    steps.done("heat to the warning")
    url = f"/api/alarms/{alarm['id']}/acknowledge"
    assert client.post(url, headers=support).status_code == 403
    assert client.post(url, headers=lab).status_code == 403
    acknowledged = client.post(url, headers=operator)
    assert acknowledged.status_code == 200, acknowledged.text
    assert acknowledged.json()["acknowledged_by"] == "operator"
    telemetry.wait(alarm_change("acknowledged", "cpu_warning"), after=mark)
    server.sim.load = 0.0
    cleared = telemetry.wait(alarm_change("cleared", "cpu_warning"), PATIENCE_S, after=mark)
    assert cleared["alarm"]["acknowledged_by"] == "operator" and cleared["alarm"]["cleared_at"]
    assert not [m for m in telemetry.of_type("alarm") if m["alarm"]["rule"] == "cpu_critical"]
    assert not [a for a in client.get("/api/alarms", headers=support).json()
                if a["rule"].startswith("cpu_")]  # fmt: skip
    steps.done("acknowledge and cool")
