"""``vergecal measure``: the real console script on a simulated pair, and every bad input."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest

from tests.backend.cli_helpers import assert_one_line_error, run_vergecal
from tests.backend.stereo.conftest import Scene

pytestmark = pytest.mark.slow  # shares the session's rendered tank scene (~8 s once)


def run(*argv: str | Path) -> subprocess.CompletedProcess[str]:
    return run_vergecal("measure", *argv)


def pair_args(scene: Scene) -> list[str | Path]:
    return ["--left", scene.left_path, "--right", scene.right_path]


def test_json_on_a_simulated_pair(scene: Scene) -> None:
    bar = next(o for o in scene.objects if o["name"] == "bar_left")
    K, dist = np.array(scene.truth["left"]["K"]), np.array(scene.truth["left"]["dist"])
    pixel, _ = cv2.projectPoints(np.array([bar["position_m"]]), np.zeros(3), np.zeros(3), K, dist)
    x, y = pixel.ravel()
    pixel_arg = f"{x:.2f},{y:.2f}"
    done = run("--calib", scene.calib_path, *pair_args(scene), "--pixel", pixel_arg, "--json")
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    assert len(lines) == 1
    out = json.loads(lines[0])
    assert {"disparity_px", "z_m", "range_m", "point_m"} <= out.keys()
    expected = bar["range_m"] * (bar["z_m"] - bar["width_m"] / 2) / bar["z_m"]  # the front face
    assert out["range_m"] == pytest.approx(expected, rel=0.02)
    assert len(out["point_m"]) == 3 and out["point_m"][2] == out["z_m"]
    assert out["range_sigma_m"] > 0
    assert out["valid_fraction"] == 1.0 and out["low_support"] is False


def test_text_output(scene: Scene) -> None:
    done = run("--calib", scene.calib_path, *pair_args(scene), "--pixel", "347.8,241.2")
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("pixel (347.8, 241.2): range 1.1")


@pytest.fixture(scope="module")
def bad_files(scene: Scene, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("bad_measure_inputs")
    files = {
        "malformed": folder / "malformed.json",
        "wrong_kind": folder / "intrinsics.json",
        "garbage_png": folder / "garbage.png",
        "small_png": folder / "small.png",
        "flat_png": folder / "flat.png",
    }
    files["malformed"].write_text("{", encoding="utf-8")
    calib = json.loads(scene.calib_path.read_text(encoding="utf-8"))
    files["wrong_kind"].write_text(json.dumps({**calib, "kind": "intrinsics"}), encoding="utf-8")
    files["garbage_png"].write_bytes(b"not a png at all")
    cv2.imwrite(str(files["small_png"]), cv2.resize(scene.left, (320, 240)))
    cv2.imwrite(str(files["flat_png"]), np.full_like(scene.left, 128))
    return files


@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("missing_calib", "does not exist"),
        ("malformed_calib", "not valid JSON"),
        ("wrong_kind", "'kind' is 'intrinsics'"),
        ("missing_image", "--left: cannot read"),
        ("garbage_image", "--right:"),
        ("other_size", "the left image is 320x240"),
        ("pixel_outside", "outside the 646x482 image"),
        ("pixel_malformed", "--pixel must be X,Y"),
        ("range_malformed", "--range must be MIN,MAX"),
        ("range_reversed", "--range must satisfy 0 < MIN < MAX"),
        ("window_even", "--window must be an odd"),
        ("no_disparity", "no valid disparity"),
    ],
)
def test_bad_input_one_line_exit_2(
    scene: Scene, bad_files: dict[str, Path], case: str, message: str
) -> None:
    calib: str | Path = scene.calib_path
    left: str | Path = scene.left_path
    right: str | Path = scene.right_path
    extra = ["--pixel", "300,200"]
    if case == "missing_calib":
        calib = scene.folder / "nope.json"
    elif case == "malformed_calib":
        calib = bad_files["malformed"]
    elif case == "wrong_kind":
        calib = bad_files["wrong_kind"]
    elif case == "missing_image":
        left = scene.folder / "nope.png"
    elif case == "garbage_image":
        right = bad_files["garbage_png"]
    elif case == "other_size":
        left = bad_files["small_png"]
    elif case == "pixel_outside":
        extra = ["--pixel", "700,10"]
    elif case == "pixel_malformed":
        extra = ["--pixel", "300;200"]
    elif case == "range_malformed":
        extra += ["--range", "near,far"]
    elif case == "range_reversed":
        extra += ["--range", "5,1"]
    elif case == "window_even":
        extra += ["--window", "4"]
    elif case == "no_disparity":
        left = right = bad_files["flat_png"]
    done = run("--calib", calib, "--left", left, "--right", right, *extra, "--json")
    assert_one_line_error(done, message)
    assert done.stderr.startswith("vergecal: error: ")


def test_missing_required_option_is_one_line() -> None:
    done = run("--left", "l.png", "--right", "r.png", "--pixel", "1,1")
    assert done.returncode == 2
    assert len(done.stderr.strip().splitlines()) == 1
    assert "--calib" in done.stderr
