"""``vergecal rig``: against the firmware simulator on a real pty, in-process and as processes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from backend.cli.main import main
from hw.serial import serve_sim

REPO = Path(__file__).resolve().parents[3]


def vergecal(*argv: str) -> list[str]:
    return [sys.executable, "-m", "backend.cli.main", *argv]


def test_moves_status_and_telemetry_in_process(capsys) -> None:
    with serve_sim() as server:
        port = server.device_path
        assert main(["rig", "--port", port, "verge", "-2", "--json"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["command"] == "verge"
        assert out["positions"] == out["targets"] == [-2, -2]
        assert main(["rig", "--port", port, "goto", "R", "3"]) == 0
        assert "positions L=-2 R=3" in capsys.readouterr().out
        assert main(["rig", "--port", port, "limits", "L", "-4", "4"]) == 0
        capsys.readouterr()
        assert main(["rig", "status", "--port", port, "--json"]) == 0  # --port after works too
        status = json.loads(capsys.readouterr().out)
        assert status["limits"] == {"L": [-4, 4], "R": [-8, 8]}
        assert main(["rig", "--port", port, "telemetry", "--count", "3", "--json"]) == 0
        samples = json.loads(capsys.readouterr().out)["samples"]
        assert len(samples) == 3
        assert {"cpu_c", "rh_pct", "supply_v", "steps", "state"} <= set(samples[0])
        assert main(["rig", "--port", port, "home"]) == 0
        assert main(["rig", "--port", port, "shutdown", "--json"]) == 0
        assert json.loads(capsys.readouterr().out.splitlines()[-1])["state"] == "SHUTDOWN"


def test_a_refused_command_is_one_line_and_exit_2(capsys) -> None:
    with serve_sim() as server:
        assert main(["rig", "--port", server.device_path, "goto", "L", "9"]) == 2
        err = capsys.readouterr().err
        assert err.strip() == "vergecal: error: the rig refused goto: limit"
        assert main(["rig", "--port", server.device_path, "limits", "L", "2", "8"]) == 2
        assert "refused limits: args" in capsys.readouterr().err


def test_bad_arguments_exit_2(tmp_path, capsys) -> None:
    for argv in (
        ["rig", "--port", "x", "move", "Q", "3"],
        ["rig", "--port", "x", "move", "L", "three"],
        ["rig", "--port", "x", "fly"],
        ["rig"],
    ):
        with pytest.raises(SystemExit) as exit_:
            main(argv)
        assert exit_.value.code == 2
        assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert main(["rig", "move", "L", "1"]) == 2
    assert "--port" in capsys.readouterr().err
    assert main(["rig", "--port", str(tmp_path / "none"), "status"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("vergecal: error: cannot open") and "No such file" in err
    assert len(err.splitlines()) == 1
    assert main(["rig", "--port", "serial://?baud=9", "status"]) == 2
    assert main(["rig", "simulate", "--load", "2"]) == 2
    assert main(["rig", "--port", "x", "telemetry", "--count", "0", "--json"]) == 2


def test_simulate_serves_the_rig_until_interrupted(tmp_path) -> None:
    link = tmp_path / "serial-by-id-rig"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    sim = subprocess.Popen(
        vergecal("rig", "simulate", "--link", str(link)),
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert sim.stdout is not None
        assert sim.stdout.readline().strip() == str(link)
        done = subprocess.run(
            vergecal("rig", "--port", str(link), "move", "L", "2", "--json"),
            cwd=REPO,
            env=env,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert done.returncode == 0, done.stderr
        assert json.loads(done.stdout)["positions"] == [2, 0]
    finally:
        sim.send_signal(signal.SIGINT)
        try:
            code = sim.wait(timeout=30)
        finally:
            if sim.poll() is None:
                sim.kill()
    assert code == 0
    assert not link.exists()


@pytest.mark.slow
def test_simulate_with_a_leak_shows_humidity_rising(tmp_path) -> None:
    from hw.serial import SerialLink, TelemetryReader

    link_path = tmp_path / "leaky-rig"
    sim = subprocess.Popen(
        vergecal("rig", "simulate", "--link", str(link_path), "--leak", "30", "--time-scale", "10"),
        cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        assert sim.stdout is not None and sim.stdout.readline().strip() == str(link_path)
        with SerialLink(str(link_path)) as link:
            reader = TelemetryReader(link)
            humidity: list[float] = []
            for _ in range(120):  # DHT11 readings every 2 s; 5 %RH per second of physics
                sample = reader.latest()
                if sample is not None and sample.rh_pct == sample.rh_pct:  # not nan
                    if not humidity or sample.rh_pct != humidity[-1]:
                        humidity.append(sample.rh_pct)
                if len(humidity) >= 3:
                    break
                time.sleep(0.1)
        assert len(humidity) >= 3 and humidity[-1] - humidity[0] >= 10.0, humidity
    finally:
        sim.send_signal(signal.SIGINT)
        sim.wait(timeout=30)


def test_simulate_refuses_a_negative_leak(capsys) -> None:
    assert main(["rig", "simulate", "--leak", "-1"]) == 2
    assert "--leak" in capsys.readouterr().err
