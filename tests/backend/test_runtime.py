"""``RigRuntime``'s health texts: each part's detail says what it is once."""

from __future__ import annotations

import time
from pathlib import Path

from backend.runtime import RigRuntime
from hw.serial.pty_server import serve_sim
from tests.backend.service_helpers import app_settings

PATIENCE_S = 30.0
"""How long the controller may take to answer (a hang guard, not a limit)."""


def _controller_detail(runtime: RigRuntime) -> str:
    deadline = time.monotonic() + PATIENCE_S
    while not runtime.status()["controller"].ok:
        assert time.monotonic() < deadline, runtime.status()["controller"]
        time.sleep(0.02)
    return runtime.status()["controller"].detail


def test_the_controller_detail_names_its_port_once(tmp_path: Path) -> None:
    port = tmp_path / "rigtty"
    with serve_sim(link_path=str(port)):
        runtime = RigRuntime(app_settings(tmp_path, serial=str(port)))
        runtime.start()
        try:
            assert _controller_detail(runtime) == str(port)  # not "PORT on PORT"
        finally:
            runtime.stop()


def test_the_simulated_controller_says_so_and_names_its_pty(tmp_path: Path) -> None:
    runtime = RigRuntime(app_settings(tmp_path, serial="sim"))
    runtime.start()
    try:
        detail = _controller_detail(runtime)
        assert detail.startswith("firmware simulator on /dev/pts/"), detail
    finally:
        runtime.stop()


def test_a_latched_shutdown_is_unhealthy_and_says_how_to_clear_it(tmp_path: Path) -> None:
    runtime = RigRuntime(app_settings(tmp_path, serial="sim"))
    runtime.start()
    try:
        _controller_detail(runtime)
        assert runtime.stepper is not None and runtime.telemetry is not None
        runtime.stepper.shutdown()
        runtime.telemetry.wait_samples(2, PATIENCE_S)
        part = runtime.status()["controller"]
        assert not part.ok
        assert "SHUTDOWN latched by the service at " in part.detail, part.detail
        assert "restart the service" in part.detail and "power-cycle" in part.detail
        runtime.shutdown_rule = lambda: "cpu_critical"
        assert "SHUTDOWN latched by cpu_critical at " in runtime.status()["controller"].detail
    finally:
        runtime.stop()
