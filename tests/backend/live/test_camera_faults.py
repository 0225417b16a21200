"""Cameras failing through the running app: a camera that stops mid-run (unplugged, or its stream
ends), one that returns garbage (a wrong-size frame, a truncated one, left and right of different
sizes, all-zero images), and each coming back.

The cameras are ``fault://`` sources (``tests/backend/live/fault_cameras.py``), registered
through ``hw.cameras``' URL scheme, so the app reads them as any camera: through
``StereoSource``'s checks, ``RigRuntime``'s camera thread and the live pipeline. Each fault must
leave the service answering, ``/api/health`` naming it, the pipeline's status counting and
labelling it, and, when good pairs come back, the pipeline producing results again (so no
thread died).
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from hw.cameras import SCHEMES, register_scheme
from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, login
from tests.backend.live import fault_cameras
from tests.backend.live.fault_cameras import PLANS, FaultPlan
from tests.backend.monitor.monitor_app import poll
from tests.backend.service_helpers import app_settings, running_app
from tests.backend.ws_clients import WsReader, ws_url

pytestmark = pytest.mark.slow

PLAN = "rig"
CAMERAS = f"fault://{PLAN}?fps=20"
PATIENCE_S = 30.0
"""How long the app may take to notice or recover (a hang guard, not a limit)."""


class App:
    """The running app on fault cameras, with an admin's log-in."""

    def __init__(self, client: httpx.Client, base: str, plan: FaultPlan) -> None:
        self.client, self.base, self.plan = client, base, plan
        self.headers = login(client, "admin", ADMIN_PASSWORD)

    def cameras(self) -> dict[str, Any]:
        """The cameras' part of ``/api/health`` (no log-in needed)."""
        response = self.client.get("/api/health")
        assert response.status_code == 200, response.text
        part: dict[str, Any] = response.json()["parts"]["cameras"]
        return part

    def live(self) -> dict[str, Any]:
        """``/api/live/status``."""
        response = self.client.get("/api/live/status", headers=self.headers)
        assert response.status_code == 200, response.text
        status: dict[str, Any] = response.json()
        return status

    def healthy(self) -> dict[str, Any]:
        """Wait for good pairs to be processed again (health ok, new results); the status."""
        poll(self.cameras, lambda part: part["ok"], PATIENCE_S)
        before = self.live()["processed"]
        status: dict[str, Any] = poll(
            self.live,
            lambda s: s["state"] == "running" and s["processed"] >= before + 3,
            PATIENCE_S,
        )
        return status


@pytest.fixture(scope="module")
def app(tmp_path_factory: pytest.TempPathFactory) -> Iterator[App]:
    plan = PLANS[PLAN] = FaultPlan()
    register_scheme("fault", fault_cameras.__name__)
    settings = app_settings(
        tmp_path_factory.mktemp("faults"), admin_password=ADMIN_PASSWORD, cameras=CAMERAS
    )
    try:
        with running_app(settings) as base, httpx.Client(base_url=base, timeout=30) as client:
            yield App(client, base, plan)
    finally:
        SCHEMES.pop("fault", None)
        PLANS.pop(PLAN, None)


@pytest.fixture
def good(app: App) -> App:
    """The app with the cameras working and the pipeline running."""
    app.plan.set("good")
    app.healthy()
    return app


GARBAGE = [
    ("wrong_size", "frame size changed from (160, 120) to (320, 240) mid-stream"),
    ("truncated", "frame size changed from (160, 120) to (160, 60) mid-stream"),
    ("mismatch", "left and right frames differ in shape: (120, 160, 3) vs (120, 80, 3)"),
    ("zeros", "both images are blank (every pixel 0)"),
]


@pytest.mark.parametrize(("mode", "says"), GARBAGE, ids=[mode for mode, _ in GARBAGE])
def test_garbage_is_refused_counted_labelled_and_good_pairs_pass_again(
    good: App, mode: str, says: str
) -> None:
    before = good.live()
    opens = good.plan.opens
    good.plan.set(mode)
    bad = poll(good.live, lambda s: s["garbage"] >= before["garbage"] + 3, PATIENCE_S)
    assert bad["state"] == "error" and bad["detail"] == f"the cameras: bad frame: {says}"
    part = poll(good.cameras, lambda p: not p["ok"], PATIENCE_S)
    assert says in part["detail"] and "bad frames in a row" in part["detail"], part
    assert good.client.get("/api/rig/frames/left.jpg", headers=good.headers).status_code == 200
    assert good.client.get("/api/rig/state", headers=good.headers).status_code == 200

    good.plan.set("good")
    after = good.healthy()
    assert good.plan.opens == opens  # read on: a bad frame does not reopen the cameras
    assert after["source_errors"] == before["source_errors"]
    assert after["last"]["error"] is None and after["detail"].startswith("pair ")


@pytest.mark.parametrize(
    ("mode", "says"),
    [("raise", "camera unplugged (test fault)"), ("end", "the source ended")],
    ids=["unplugged", "ended"],
)
def test_a_camera_that_stops_mid_run_and_comes_back(good: App, mode: str, says: str) -> None:
    before = good.live()
    opens = good.plan.opens
    good.plan.set(mode)
    stopped = poll(good.live, lambda s: s["source_errors"] > before["source_errors"], PATIENCE_S)
    assert stopped["state"] == "error" and says in stopped["detail"], stopped
    part = poll(good.cameras, lambda p: not p["ok"], PATIENCE_S)
    assert part["detail"].startswith(CAMERAS) and "retrying" in part["detail"], part
    # while it stays away, reopening fails every couple of seconds and says so
    again = poll(good.live, lambda s: s["source_errors"] >= stopped["source_errors"] + 1)
    assert "cannot open: no camera" in again["detail"]
    assert "cannot open: no camera" in good.cameras()["detail"]
    assert good.client.get("/api/rig/state", headers=good.headers).status_code == 200

    good.plan.set("good")
    good.healthy()
    assert good.plan.opens >= opens + 2  # reopened after it came back


def test_the_threads_live_on_and_the_stream_resumes(good: App) -> None:
    with WsReader(ws_url(good.base, "/api/ws/live", good.headers, images="left")) as live:
        live.wait(lambda m: m["type"] == "frame", PATIENCE_S)
        for mode in ("mismatch", "raise", "zeros", "end"):
            good.plan.set(mode)
            poll(good.cameras, lambda p: not p["ok"], PATIENCE_S)
            good.plan.set("good")
            good.healthy()
        mark = live.mark()
        frame = live.wait(lambda m: m["type"] == "frame", PATIENCE_S, after=mark)
    assert frame["error"] is None and frame["seq"] >= 0
    names = {thread.name for thread in threading.enumerate()}
    assert {"cameras", "live-pipeline", "rig watch"} <= names, names
