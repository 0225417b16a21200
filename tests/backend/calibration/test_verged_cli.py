"""The real console script: ``vergecal calibrate verged``, the predict form and every bad input."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from backend.calibration import PairDetection, calibrate_stereo
from tests.backend.calibration.conftest import OPENCV_BOARD
from tests.backend.calibration.test_verged import _params, write_verged_model
from tests.backend.cli_helpers import assert_one_line_error, run_vergecal


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return run_vergecal("calibrate", "verged", *args)


@pytest.fixture
def model_file(tmp_path: Path) -> Path:
    return write_verged_model(tmp_path / "model.json")


def test_predict_json_and_out(model_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "calib.json"
    result = _run("--model", str(model_file), "--predict", "-2", "--out", str(out), "--json")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    for key in ("image_size", "left", "right", "R", "T", "baseline_m", "rectification"):
        assert key in data
    assert data["kind"] == "stereo" and data["model"] == "pinhole" and not data["extrapolated"]
    assert data["provenance"]["method"].startswith("predicted by the verged model at S=-2")
    assert data["provenance"]["argv"][:3] == ["vergecal", "calibrate", "verged"]
    assert json.loads(out.read_text()) == data
    assert data["T"] == pytest.approx(_params(np.array([-2]))[0][3:].tolist(), abs=1e-12)


def test_extrapolation_needs_the_flag(model_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "calib.json"
    refused = _run("--model", str(model_file), "--predict", "2", "--out", str(out))
    assert_one_line_error(refused, "outside the calibrated range [-3, 0]")
    assert "--allow-extrapolation" in refused.stderr and not out.exists()
    allowed = _run("--model", str(model_file), "--predict", "2", "--allow-extrapolation", "--json")
    assert allowed.returncode == 0, allowed.stderr
    data = json.loads(allowed.stdout)
    assert data["extrapolated"] and data["provenance"]["method"].startswith("extrapolated")


@pytest.mark.parametrize(
    ("positions", "match"),
    [
        (["-3=a", "0=b"], "3 or more verge positions, got 2"),
        (["-3=a", "-2=b", "-3=c"], "verge position -3 given more than once"),
        (["-3=a", "two=b", "0=c"], "STEPS=DIR with integer STEPS, got 'two=b'"),
        (["-3", "-2=b", "0=c"], "STEPS=DIR"),
        (["-3=", "-2=b", "0=c"], "STEPS=DIR"),
    ],
)
def test_bad_positions(positions: list[str], match: str, model_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "m.json"
    args = [a for p in positions for a in ("--position", p)]
    result = _run(
        "--intrinsics", str(model_file), *args, "--board", "9x6", "--square", "0.072",
        "--out", str(out),
    )  # fmt: skip
    assert_one_line_error(result, match)
    assert not out.exists()


def test_wrong_kinds_and_missing_files(model_file: Path, tmp_path: Path) -> None:
    stereo = tmp_path / "stereo.json"
    stereo.write_text(json.dumps({"kind": "stereo"}))
    out = tmp_path / "out.json"
    positions = ["--position", "-3=a", "--position", "-2=b", "--position", "0=c"]
    board = ["--board", "9x6", "--square", "0.072"]
    fit = _run("--intrinsics", str(model_file), *positions, *board, "--out", str(out))
    assert_one_line_error(fit, "not a stereo calibration")
    predict = _run("--model", str(stereo), "--predict", "-1", "--out", str(out))
    assert_one_line_error(predict, "not a verged model")
    missing = _run("--model", str(tmp_path / "none.json"), "--predict", "-1")
    assert_one_line_error(missing, "cannot read")
    broken = tmp_path / "broken.json"
    broken.write_text("{")
    assert_one_line_error(_run("--model", str(broken), "--predict", "-1"), "malformed JSON")
    assert not out.exists()


def test_missing_folders_and_forms(model_file: Path, tmp_path: Path) -> None:
    calib = tmp_path / "calib.json"
    calib.write_text(json.dumps({"kind": "stereo"}))
    no_dir = _run("--model", str(model_file), "--predict", "-1", "--out", "/no/such/x.json")
    assert_one_line_error(no_dir, "--out: no such folder")
    assert_one_line_error(_run("--model", str(model_file)), "--model needs --predict")
    assert_one_line_error(_run("--predict", "-1"), "--predict needs --model")
    assert_one_line_error(_run("--position", "-3=a"), "needs --intrinsics")
    both = _run("--model", str(model_file), "--predict", "-1", "--position", "0=a")
    assert_one_line_error(both, "does not take --position")


def test_fit_on_real_pairs_and_bad_folders(
    opencv_pairs: Path, opencv_detections: list[PairDetection], tmp_path: Path
) -> None:
    calib = tmp_path / "calib.json"
    calib.write_text(calibrate_stereo(opencv_detections, OPENCV_BOARD).to_json())
    board = ["--board", "9x6", "--square", "1.0"]
    out = tmp_path / "model.json"
    # the same pairs at three "positions" (a rig that did not move): a flat model
    # (the space form "--position -1=DIR" must parse too)
    positions = ["--position", f"-1={opencv_pairs}", f"--position=0={opencv_pairs}"]
    fit = _run(
        "--intrinsics", str(calib), *positions, "--position", f"1={opencv_pairs}", *board,
        "--out", str(out),
    )  # fmt: skip
    assert fit.returncode == 0, fit.stderr
    assert "verged model over positions [-1, 0, 1]" in fit.stdout
    data = json.loads(out.read_text())
    assert data["kind"] == "verged_model" and max(map(abs, data["coefficients"]["yaw"][1:])) < 1e-9
    assert data["provenance"]["positions"][0]["views_used"] == 13
    empty = tmp_path / "empty"
    empty.mkdir()
    out.unlink()
    bad = _run("--intrinsics", str(calib), *positions, "--position", f"1={empty}", *board,
               "--out", str(out))  # fmt: skip
    assert_one_line_error(bad, "no image pairs")
    missing = _run("--intrinsics", str(calib), *positions, "--position", "1=/no/such", *board)
    assert_one_line_error(missing, "no such pairs folder")
    default_board = _run("--intrinsics", str(calib), *positions, "--position",
                         f"1={opencv_pairs}", "--json")  # fmt: skip
    assert default_board.returncode == 0, default_board.stderr
    assert json.loads(default_board.stdout)["board"] == {"cols": 9, "rows": 6, "square_m": 1.0}
    half = _run("--intrinsics", str(calib), *positions, "--board", "9x6")
    assert_one_line_error(half, "give --board and --square together")
    wrong_board = _run("--intrinsics", str(calib), *positions, "--position",
                       f"1={opencv_pairs}", "--board", "7x5", "--square", "1.0")  # fmt: skip
    assert_one_line_error(wrong_board, "position -1")
    assert not out.exists()
