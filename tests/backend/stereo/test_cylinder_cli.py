"""`vergecal measure --region X0,Y0,X1,Y1 --fit cylinder`: the console script, tank scene."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests.backend.cli_helpers import assert_one_line_error
from tests.backend.stereo.conftest import Scene
from tests.backend.stereo.test_cylinder_scene import pipe_region, truth_axis
from tests.backend.stereo.test_measure_cli import run

pytestmark = pytest.mark.slow  # shares the session's rendered tank scene (~8 s once)


def base_args(scene: Scene) -> list[str | Path]:
    return ["--calib", scene.calib_path, "--left", scene.left_path, "--right", scene.right_path]


def region_arg(scene: Scene) -> str:
    return ",".join(f"{v:.1f}" for v in pipe_region(scene))


def test_json(scene: Scene) -> None:
    done = run(*base_args(scene), "--region", region_arg(scene), "--fit", "cylinder", "--json")
    assert done.returncode == 0, done.stderr
    (line,) = done.stdout.strip().splitlines()
    out = json.loads(line)
    point, a, radius = truth_axis(scene)
    assert out["radius_m"] == pytest.approx(radius, rel=0.05)
    assert out["axis_distance_m"] == pytest.approx(np.linalg.norm(point), abs=0.01)
    assert abs(np.dot(out["axis_direction"], a)) > np.cos(np.radians(1.0))
    assert len(out["axis_point_m"]) == 3 and len(out["extent_m"]) == 2
    assert out["region"] == pytest.approx([float(v) for v in region_arg(scene).split(",")])
    assert out["threshold_derived"] is True
    assert 0 < out["inlier_count"] <= out["point_count"]
    assert out["min_disparity"] >= 0 and out["num_disparities"] % 16 == 0


def test_text_with_options(scene: Scene) -> None:
    done = run(
        *base_args(scene), "--region", region_arg(scene), "--fit", "cylinder",
        "--threshold", "0.01", "--radius", "0.02,0.1",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    (line,) = done.stdout.strip().splitlines()
    assert line.startswith(f"cylinder in region {region_arg(scene)}: axis distance 2.72")
    assert "within 10.0 mm" in line and "radius 0.05" in line


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--region", "1,2,3", "--fit", "cylinder"], "--region must be X0,Y0,X1,Y1"),
        (["--region", "a,b,c,d", "--fit", "cylinder"], "--region must be X0,Y0,X1,Y1"),
        (["--region", "5,5,1,1", "--fit", "cylinder"], "--region must satisfy X0 < X1"),
        (["--region", "0,0,inf,9", "--fit", "cylinder"], "--region must be finite"),
        (["--region", "0,0,700,10", "--fit", "cylinder"], "not inside the 646x482 image"),
        (["--region", "0,0,20,20", "--fit", "cylinder"], "finite points, a cylinder fit needs"),
        (["--region", "440,60,500,420"], "--region needs --fit cylinder"),
        (["--pixel", "300,200", "--fit", "cylinder"], "--fit needs --region"),
        (["--region", "1,1,9,9", "--pixel", "3,4"], "not allowed with argument --region"),
        (["--region", "1,1,9,9", "--fit", "sphere"], "invalid choice: 'sphere'"),
        (["--region", "1,1,9,9", "--fit", "cylinder", "--radius", "0.2,0.1"], "--radius must"),
        (["--region", "1,1,9,9", "--fit", "cylinder", "--threshold", "0"], "--threshold must"),
        (["--fit", "cylinder"], "one of the arguments --pixel --region is required"),
    ],
)
def test_bad_input_one_line_exit_2(scene: Scene, extra: list[str], message: str) -> None:
    done = run(*base_args(scene), *extra, "--json")
    assert_one_line_error(done, message)
