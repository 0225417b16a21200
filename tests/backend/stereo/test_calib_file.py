"""The calibration file loader: a valid file round-trips, every bad field is named."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from backend.stereo import CalibrationFileError, load_stereo_calibration
from tests.backend.stereo.helpers import calibration_from_truth

TRUTH: dict[str, Any] = {
    "medium": "air",
    "left": {
        "K": [[812.5, 0.0, 322.75], [0.0, 812.5, 240.75], [0.0, 0.0, 1.0]],
        "dist": [-0.12, 0.05, 0.0, 0.0, 0.0],
        "image_size": [646, 482],
    },
    "right": {
        "K": [[822.3, 0.0, 322.75], [0.0, 822.3, 240.75], [0.0, 0.0, 1.0]],
        "dist": [-0.12, 0.05, 0.0, 0.0, 0.0],
        "image_size": [646, 482],
    },
    "R": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    "T": [-0.29, 0.0, 0.0],
}


def write(tmp_path: Path, data: Any) -> Path:
    path = tmp_path / "calib.json"
    path.write_text(json.dumps(data), encoding="utf-8")
    return path


def test_valid_file_loads(tmp_path: Path) -> None:
    model = load_stereo_calibration(write(tmp_path, calibration_from_truth(TRUTH)))
    assert model.image_size == (646, 482)
    assert model.left.K_array[0, 0] == 812.5
    assert model.right.dist == (-0.12, 0.05, 0.0, 0.0, 0.0)
    np.testing.assert_allclose(model.T_right_left, (-0.29, 0.0, 0.0))
    assert model.baseline_m == pytest.approx(0.29)
    assert model.medium == "air"
    again = load_stereo_calibration(write(tmp_path, calibration_from_truth(TRUTH)))
    assert again == model and hash(again) == hash(model)


def _set(data: dict[str, Any], dotted: str, value: Any) -> None:
    *parents, last = dotted.split(".")
    for key in parents:
        data = data[key]
    if value is KeyError:
        del data[last]
    else:
        data[last] = value


@pytest.mark.parametrize(
    ("field", "value", "named"),
    [
        ("kind", "intrinsics", "'kind'"),
        ("kind", KeyError, "'kind' is missing"),
        ("model", "fisheye", "'model'"),
        ("medium", "oil", "'medium'"),
        ("image_size", [646], "'image_size'"),
        ("image_size", [646.5, 482], "'image_size'"),
        ("image_size", [0, 482], "'image_size'"),
        ("left", KeyError, "'left' is missing"),
        ("left.K", [[1, 0], [0, 1]], "'left.K'"),
        ("left.K", [[-1, 0, 0], [0, 1, 0], [0, 0, 1]], "'left.K'"),
        ("right.K", "eye", "'right.K'"),
        ("right.dist", [0.1, 0.0], "'right.dist'"),
        ("right.dist", [0.1, 0.0, 0.0, 0.0, "x"], "'right.dist'"),
        ("left.rms_px", KeyError, "'left.rms_px' is missing"),
        ("left.rms_px", -1.0, "'left.rms_px'"),
        ("R", [[2, 0, 0], [0, 1, 0], [0, 0, 1]], "'R'"),
        ("R", [[1, 0, 0], [0, 1, 0]], "'R'"),
        ("T", [0.0, 0.0, 0.0], "'T'"),
        ("T", [-0.29, 0.0, True], "'T'"),
        ("T", KeyError, "'T' is missing"),
    ],
)
def test_bad_field_is_named(tmp_path: Path, field: str, value: Any, named: str) -> None:
    data = copy.deepcopy(calibration_from_truth(TRUTH))
    _set(data, field, value)
    with pytest.raises(CalibrationFileError, match=named) as info:
        load_stereo_calibration(write(tmp_path, data))
    assert "\n" not in str(info.value)


def test_missing_unreadable_and_malformed_files(tmp_path: Path) -> None:
    with pytest.raises(CalibrationFileError, match="does not exist"):
        load_stereo_calibration(tmp_path / "nope.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json", encoding="utf-8")
    with pytest.raises(CalibrationFileError, match="not valid JSON"):
        load_stereo_calibration(bad)
    with pytest.raises(CalibrationFileError, match="JSON object"):
        load_stereo_calibration(write(tmp_path, [1, 2, 3]))
