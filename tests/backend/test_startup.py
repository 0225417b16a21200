"""Start-up with a config file and with missing, late or wrong hardware (``vergecal serve``).

Configuration errors (a misspelt setting, a malformed camera or serial URL) are refused at
start, exit 2, one line. Hardware problems (no folder yet, no port yet, a port that is not the
controller) leave the dashboard served, ``/api/health`` saying what is wrong and what to check,
one log line per problem, and a device that appears later is picked up.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import cv2
import numpy as np
import pytest

from backend.config import ConfigFileError, Settings, check_config_file, load_settings
from backend.hardware_checks import ConfigError, check_serial_url, check_urls
from tests.backend.serve_process import health_until, log_until, run_serve, serving, wait_for

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "config" / "real-rig.env"


# -- the config file ------------------------------------------------------------------------------


def test_the_example_real_rig_file_is_valid_and_names_real_hardware() -> None:
    check_config_file(EXAMPLE)
    settings = load_settings(EXAMPLE)
    check_urls(settings)
    assert settings.cameras.startswith("v4l2://") and "," in settings.cameras
    assert settings.serial == "serial:///dev/ttyUSB0?baud=115200"
    text = EXAMPLE.read_text()
    assert "# VERGECAL_DATABASE_URL=postgresql" in text and "aravis://" in text


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "VERGECAL_CAMERA=v4l2://0,1\n",
            "unknown setting VERGECAL_CAMERA (did you mean VERGECAL_CAMERAS?)",
        ),
        (
            "# ok\n\nVERGECAL_SERIALL=sim\n",
            ":3: unknown setting VERGECAL_SERIALL (did you mean VERGECAL_SERIAL?)",
        ),
        ("PORT=8000\n", "unknown setting PORT (did you mean VERGECAL_PORT?)"),
        ("VERGECAL_NONSENSE_THING=1\n", "unknown setting VERGECAL_NONSENSE_THING"),
        ("VERGECAL_PORT 8000\n", ":1: expected VERGECAL_NAME=value"),
    ],
)
def test_a_bad_config_file_is_refused_naming_the_line(
    tmp_path: Path, text: str, message: str
) -> None:
    path = tmp_path / "rig.env"
    path.write_text(text)
    with pytest.raises(ConfigFileError, match=None) as caught:
        load_settings(path)
    assert message in str(caught.value) and str(path) in str(caught.value)


def test_a_config_file_with_export_and_comments_is_read(tmp_path: Path) -> None:
    path = tmp_path / "rig.env"
    path.write_text("# rig\nexport VERGECAL_RIG=tank\n  VERGECAL_MEDIUM=air  \n")
    settings = load_settings(path)
    assert (settings.rig, settings.medium) == ("tank", "air")


def test_a_missing_config_file_is_one_line(tmp_path: Path) -> None:
    with pytest.raises(ConfigFileError, match="does not exist"):
        check_config_file(tmp_path / "nope.env")


@pytest.mark.parametrize(
    ("field", "url", "message"),
    [
        ("cameras", "usb://0,1", "VERGECAL_CAMERAS: unknown camera source scheme usb://"),
        ("cameras", "v4l2://0,1?fps=fast", "VERGECAL_CAMERAS: 'v4l2://0,1?fps=fast': option fps"),
        ("cameras", "v4l2://0,1?fsp=5", "unknown option(s) fsp for v4l2://"),
        ("cameras", "v4l2://0", "expected 2 comma-separated device indices"),
        ("cameras", "file://", "expected a folder path"),
        ("cameras", "sim://?target=moon", "option target='moon'"),
        ("cameras", "aravis://a,b?trigger=never", "option trigger='never'"),
        ("serial", "usb:///dev/ttyUSB0", "VERGECAL_SERIAL: unknown port URL scheme usb://"),
        ("serial", "serial:///dev/ttyUSB0?baud=fast", "bad baud rate"),
        ("serial", "serial:///dev/ttyUSB0?speed=9600", "unknown option(s) speed"),
        ("serial", "serial://", "no device path"),
    ],
)
def test_malformed_hardware_urls_are_configuration_errors(
    field: str, url: str, message: str
) -> None:
    settings = Settings(**{field: url})  # type: ignore[arg-type]
    with pytest.raises(ConfigError) as caught:
        check_urls(settings)
    assert message in str(caught.value)


@pytest.mark.parametrize("url", ["sim", "/dev/ttyUSB9", "serial:///dev/ttyUSB0", "loop://"])
def test_well_formed_serial_urls_pass_whatever_is_plugged_in(url: str) -> None:
    check_serial_url(url)


# -- refusals through the CLI ---------------------------------------------------------------------


def test_serve_refuses_a_misspelt_setting_in_the_config_file(tmp_path: Path) -> None:
    path = tmp_path / "rig.env"
    path.write_text("VERGECAL_SERIAL=/dev/ttyUSB0\nVERGECAL_CAMERA=v4l2://0,1\n")
    done = run_serve(["--config", str(path)])
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        f"vergecal: error: {path}:2: unknown setting VERGECAL_CAMERA "
        "(did you mean VERGECAL_CAMERAS?)"
    ]


def test_serve_names_the_setting_of_a_bad_value_in_the_config_file(tmp_path: Path) -> None:
    path = tmp_path / "rig.env"
    path.write_text("VERGECAL_MEDIUM=mud\n")
    done = run_serve(["--config", str(path)])
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1
    assert "VERGECAL_MEDIUM" in done.stderr and "'mud'" in done.stderr


@pytest.mark.parametrize(
    ("env", "message"),
    [
        ({"VERGECAL_CAMERAS": "webcam://0,1"}, "VERGECAL_CAMERAS: unknown camera source scheme"),
        ({"VERGECAL_CAMERAS": "file:///x?fps=1&fps=2"}, "option 'fps' given twice"),
        ({"VERGECAL_SERIAL": "serial:///dev/ttyUSB0?baud=x"}, "VERGECAL_SERIAL: bad baud rate"),
    ],
)
def test_serve_refuses_malformed_hardware_urls_in_one_line(
    tmp_path: Path, env: dict[str, str], message: str
) -> None:
    done = run_serve(["--port", "1"], VERGECAL_DATA_DIR=str(tmp_path / "var"), **env)
    assert done.returncode == 2, done.stderr
    assert message in done.stderr and len(done.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "var").exists()  # refused before anything started


def test_serve_check_prints_a_table_and_exits_1_on_missing_hardware(tmp_path: Path) -> None:
    env = {
        "VERGECAL_SERIAL": str(tmp_path / "ttyNONE"),
        "VERGECAL_CAMERAS": f"file://{tmp_path / 'pairs'}",
    }
    done = run_serve(["--check"], **env)
    assert done.returncode == 1, done.stderr
    lines = done.stdout.strip().splitlines()
    assert lines[0].split() == ["part", "ok", "detail"]
    assert lines[1].startswith("cameras") and "no such pairs folder" in lines[1]
    assert lines[2].startswith("controller") and f"no such device {tmp_path}" in lines[2]
    _write_pairs(tmp_path / "pairs")
    with _wrong_device(tmp_path / "ttyNONE"):
        done = run_serve(["--check"], **env)
    assert done.returncode == 1
    cameras, controller = done.stdout.strip().splitlines()[1:]
    assert cameras.split()[:2] == ["cameras", "yes"] and "a 64x48 pair" in cameras
    assert controller.split()[:2] == ["controller", "NO"] and "no controller answers" in controller


# -- missing, late and wrong hardware through the served app --------------------------------------


def _write_pairs(folder: Path, count: int = 2) -> None:
    rng = np.random.default_rng(0)
    for side in ("left", "right"):
        (folder / side).mkdir(parents=True)
        for i in range(count):
            image = rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)
            assert cv2.imwrite(str(folder / side / f"{i:04d}.png"), image)


@contextmanager
def _wrong_device(link_path: Path) -> Iterator[None]:
    """A pty at ``link_path`` that talks NMEA like a GPS, not the rig protocol."""
    master, slave = os.openpty()
    link_path.symlink_to(os.ttyname(slave))
    stop = threading.Event()

    def chatter() -> None:
        while not stop.wait(0.1):
            try:
                os.write(master, b"$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M*47\r\n")
            except OSError:
                return

    thread = threading.Thread(target=chatter, daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()
        link_path.unlink()
        os.close(master)
        os.close(slave)


def _frontend(tmp_path: Path) -> str:
    folder = tmp_path / "dashboard"
    folder.mkdir()
    (folder / "index.html").write_text("<!doctype html><title>vergecal</title>")
    return str(folder)


@pytest.mark.slow
def test_late_cameras_and_a_wrong_then_right_controller_through_serve(tmp_path: Path) -> None:
    from hw.serial.pty_server import serve_sim

    port, pairs = tmp_path / "ttyRIG", tmp_path / "pairs"
    config = tmp_path / "rig.env"
    config.write_text(
        f"VERGECAL_CAMERAS=file://{pairs}?loop=1&fps=5\n"
        f"VERGECAL_SERIAL=serial://{port}?baud=115200\n"
        f"VERGECAL_FRONTEND_DIR={_frontend(tmp_path)}\n"
        "VERGECAL_LIVE=false\n"
    )
    with (
        _wrong_device(port),
        serving(tmp_path, "--config", str(config), VERGECAL_VIEWER="false") as base,
    ):
        assert b"vergecal" in wait_for(base, "/")  # the dashboard, whatever the hardware does
        health = health_until(
            base, lambda h: "no controller answers" in h["parts"]["controller"]["detail"]
        )
        assert health["status"] == "degraded"
        cameras, controller = health["parts"]["cameras"], health["parts"]["controller"]
        assert not cameras["ok"] and "no such pairs folder" in cameras["detail"]
        assert (
            "retrying" in cameras["detail"] and "check that the folder exists" in cameras["detail"]
        )
        assert not controller["ok"] and "not the vergecal protocol" in controller["detail"]
        assert "115200 baud" in controller["detail"] and "PROTOCOL.md" in controller["detail"]

        _write_pairs(pairs)  # the folder appears: picked up at the next retry
        health = health_until(base, lambda h: h["parts"]["cameras"]["ok"])
        assert health["parts"]["cameras"]["ok"], health
        log_until(tmp_path, " INFO backend.runtime: cameras: ok")  # logged a moment later

    log = (tmp_path / "serve.log").read_text()
    problems = [line for line in log.splitlines() if " WARNING backend.runtime: " in line]
    assert len([p for p in problems if "cameras:" in p and "no such pairs folder" in p]) == 1
    assert len([p for p in problems if "controller:" in p and "no controller" in p]) == 1

    # the wrong device unplugged, the controller plugged in instead, while the service runs
    with serving(tmp_path, "--config", str(config), VERGECAL_VIEWER="false") as base:
        with _wrong_device(port):
            health_until(base, lambda h: "no controller" in h["parts"]["controller"]["detail"])
        health = health_until(
            base, lambda h: "no such device" in h["parts"]["controller"]["detail"]
        )
        assert "dialout" in health["parts"]["controller"]["detail"]
        with serve_sim(link_path=str(port)):
            health = health_until(base, lambda h: h["parts"]["controller"]["ok"])
            assert health["parts"]["controller"]["ok"], health
            assert health["status"] == "ok", health
