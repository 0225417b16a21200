"""Rig control when the controller is in SHUTDOWN, vanishes, or was never there (real app)."""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest

from hw.protocol.framing import encode
from hw.serial.firmware_sim import FirmwareSim
from hw.serial.pty_server import PtyServer
from tests.backend.rig.rig_app import TIMEOUT_S, headers, rig_audit, seed_store, wait_until
from tests.backend.service_helpers import app_settings, running_app

pytestmark = pytest.mark.slow


def test_shutdown_refuses_moves_with_409_but_stop_still_works(tmp_path: Path) -> None:
    with PtyServer(FirmwareSim(), link_path=str(tmp_path / "ttyRIG")) as pty:
        settings = app_settings(tmp_path, serial=pty.device_path)
        seed_store(settings.data_dir)
        with running_app(settings) as base:
            auth = headers(base, "op")

            def post(path: str, body: object = None) -> httpx.Response:
                url = base + "/api/rig/" + path
                return httpx.post(url, json=body, headers=auth, timeout=TIMEOUT_S)

            assert post("verge", {"steps": -1, "wait_s": 10}).status_code == 200
            # The controller latches SHUTDOWN (as after an over-temperature): fed as a host line.
            pty.sim.feed(encode(60000, "SHUTDOWN"), pty.now_s())
            state_url = base + "/api/rig/state"
            wait_until(
                lambda: (
                    httpx.get(state_url, headers=auth, timeout=TIMEOUT_S).json()["state"]
                    == "SHUTDOWN"
                ),
                "the SHUTDOWN state",
            )
            response = post("move", {"axis": "L", "steps": 1})
            assert response.status_code == 409
            assert "SHUTDOWN" in response.json()["detail"]
            assert post("auto-verge", {"distance_m": 1.2}).status_code == 409
            assert post("stop").status_code == 200

            # The cable is pulled: 503 with the reason; plugged back: commands work again.
            pty.vanish()
            wait_until(
                lambda: (
                    not httpx.get(state_url, headers=auth, timeout=TIMEOUT_S).json()["connected"]
                ),
                "the link to notice",
            )
            response = post("stop")
            assert response.status_code == 503
            assert "not connected" in response.json()["detail"]
            pty.reappear()
            wait_until(lambda: post("stop").status_code == 200, "the link to come back")
        lines = rig_audit(settings.data_dir)
    results = [(line["action"], line["result"].split(":")[0]) for line in lines]
    assert results == [
        ("stepper.verge", "accepted"),
        ("stepper.move", "refused"),
        ("stepper.auto_verge", "refused"),
        ("stepper.stop", "accepted"),
        ("stepper.stop", "refused"),
        *[("stepper.stop", r) for _, r in results[5:]],
    ]
    assert results[-1] == ("stepper.stop", "accepted")


def test_no_controller_answers_503_and_the_state_says_why(tmp_path: Path) -> None:
    settings = app_settings(tmp_path, serial=str(tmp_path / "no-such-tty"))
    seed_store(settings.data_dir)
    with running_app(settings) as base:
        auth = headers(base, "op")
        for path, body in [("verge", {"steps": -2}), ("stop", None), ("home", None)]:
            url = base + "/api/rig/" + path
            response = httpx.post(url, json=body, headers=auth, timeout=TIMEOUT_S)
            assert response.status_code == 503, response.text
            detail = response.json()["detail"]
            assert detail.startswith("the canister controller is not connected")
            assert "no-such-tty" in detail
        state = httpx.get(base + "/api/rig/state", headers=auth, timeout=TIMEOUT_S).json()
        assert state["connected"] is False and state["state"] == "UNKNOWN"
        assert "no-such-tty" in state["controller"]
        assert state["limits"] is None
