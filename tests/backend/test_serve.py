"""``vergecal serve`` as a user starts it: a real process, a real socket on 127.0.0.1."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from tests.backend.serve_process import VERGECAL, serving
from tests.backend.serve_process import get as _get
from tests.backend.serve_process import login as _login
from tests.backend.serve_process import wait_for as _wait_for


@pytest.mark.slow
def test_serve_on_the_simulated_rig(tmp_path: Path) -> None:
    with serving(tmp_path) as base:
        health = json.loads(_wait_for(base, "/api/health"))
        assert set(health["parts"]) == {"cameras", "controller"}
        assert health["parts"]["controller"]["ok"], health
        assert _get(base + "/api/rig/frames/left.jpg")[0] == 401
        token = _login(base)
        frame = np.frombuffer(_wait_for(base, "/api/rig/frames/left.jpg", token), np.uint8)
        image = cv2.imdecode(frame, cv2.IMREAD_COLOR)
        assert image is not None and image.shape == (482, 646, 3)
        assert float(image.std()) > 5.0  # a rendered scene, not a blank frame
        for _ in range(100):
            samples = json.loads(_wait_for(base, "/api/rig/telemetry?limit=5", token))
            if samples:
                break
            time.sleep(0.1)
        sample = samples[-1]
        assert 0.0 < sample["cpu_c"] < 60.0 and 5.0 < sample["supply_v"] < 15.0
        assert sample["steps"] == [0, 0] and sample["state"] == "IDLE"
        assert _get(base + "/api/rig/frames/middle.jpg", token)[0] == 404
        assert b"vergecal" in _wait_for(base, "/")
        assert "/api/health" in json.loads(_wait_for(base, "/openapi.json"))["paths"]


@pytest.mark.slow
def test_serve_with_missing_hardware_still_answers_and_says_why(tmp_path: Path) -> None:
    env = {
        "VERGECAL_SERIAL": str(tmp_path / "no-such-port"),
        "VERGECAL_CAMERAS": f"file://{tmp_path / 'no-such-folder'}",
    }
    with serving(tmp_path, **env) as base:
        health = json.loads(_wait_for(base, "/api/health"))
        assert health["status"] == "degraded"
        assert not health["parts"]["controller"]["ok"]
        assert "no-such-port" in health["parts"]["controller"]["detail"]
        for _ in range(100):
            cameras = json.loads(_wait_for(base, "/api/health"))["parts"]["cameras"]
            if not cameras["detail"].endswith(": opening"):
                break
            time.sleep(0.1)
        assert not cameras["ok"] and "no-such-folder" in cameras["detail"]
        token = _login(base)
        assert _get(base + "/api/rig/telemetry", token)[0] == 503
        assert _get(base + "/api/rig/frames/left.jpg", token)[0] == 503
        assert b"vergecal" in _wait_for(base, "/")


@pytest.mark.parametrize(
    ("args", "message"),
    [(["--port", "70000"], "port 70000"), (["--config", "/no/such.env"], "does not exist")],
)
def test_serve_bad_arguments_exit_2_with_one_line(args: list[str], message: str) -> None:
    proc = subprocess.run([VERGECAL, "serve", *args], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_serve_on_a_port_in_use_exits_2_with_one_line() -> None:
    with socket.create_server(("127.0.0.1", 0)) as taken:
        port = taken.getsockname()[1]
        proc = subprocess.run(
            [VERGECAL, "serve", "--port", str(port)], capture_output=True, text=True, timeout=60
        )
    assert proc.returncode == 2
    assert f"cannot listen on 127.0.0.1:{port}" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize(
    ("env", "message"),
    [
        ({"VERGECAL_PORT": "abc"}, "VERGECAL_PORT"),
        ({"VERGECAL_FRONTEND_DIR": "/no/such/dir"}, "no dashboard at /no/such/dir"),
    ],
)
def test_serve_bad_settings_exit_2_with_one_line(env: dict[str, str], message: str) -> None:
    proc = subprocess.run(
        [VERGECAL, "serve"], capture_output=True, text=True, timeout=60, env={**os.environ, **env}
    )
    assert proc.returncode == 2
    assert message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_a_controller_plugged_in_after_start_is_picked_up(tmp_path: Path) -> None:
    from hw.serial.pty_server import serve_sim

    port = tmp_path / "ttyRIG"
    with serving(tmp_path, VERGECAL_SERIAL=str(port)) as base:
        controller = json.loads(_wait_for(base, "/api/health"))["parts"]["controller"]
        assert not controller["ok"] and "ttyRIG" in controller["detail"]
        with serve_sim(link_path=str(port)):
            for _ in range(100):
                controller = json.loads(_wait_for(base, "/api/health"))["parts"]["controller"]
                if controller["ok"]:
                    break
                time.sleep(0.1)
            assert controller["ok"], controller
            token = _login(base)
            for _ in range(100):
                samples = json.loads(_wait_for(base, "/api/rig/telemetry?limit=1", token))
                if samples:
                    break
                time.sleep(0.1)
            assert samples and samples[0]["state"] == "IDLE"
