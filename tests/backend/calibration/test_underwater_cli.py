"""``vergecal calibrate underwater``: the real console script end to end, and every bad input.

One rig state (``underwater_fixtures.py``): the in-air calibration from ``vergecal calibrate
stereo``, then each method with ``--out`` and ``--json``; the files it writes are read by
``vergecal measure`` on the tank scene in water. (``--search exhaustive`` is not run here: it is
the slow reference, tested on the library in ``test_underwater_maris.py``.)
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from backend.calibration.accuracy import surface_range, true_pixels
from tests.backend.calibration.test_verged import write_verged_model
from tests.backend.calibration.underwater_fixtures import RigState, rig_state, underwater
from tests.backend.cli_helpers import assert_one_line_error, run_vergecal
from tests.backend.stereo.helpers import read_image

pytestmark = pytest.mark.slow  # shares the session's renders (about two minutes once)

UNDERWATER = ("scale", "maris", "refractive")
MODEL = {"scale": "pinhole", "maris": "pinhole", "refractive": "refractive"}


@pytest.fixture(scope="module")
def state(
    sim_air: tuple[Path, dict[str, Any]],
    sim_water: tuple[Path, dict[str, Any]],
    tmp_path_factory: pytest.TempPathFactory,
) -> RigState:
    return rig_state(sim_air, sim_water, tmp_path_factory)


@pytest.mark.parametrize("method", UNDERWATER)
def test_json_and_out(state: RigState, method: str) -> None:
    data = state.json_of(method)
    assert json.loads(state.files[method].read_text(encoding="utf-8")) == data
    assert data["kind"] == "stereo" and data["medium"] == "water"
    assert data["model"] == MODEL[method]
    assert data["image_size"] == state.air.truth["left"]["image_size"]
    assert data["underwater"]["method"] == method
    assert data["provenance"]["air_calibration"] == str(state.air_calib.resolve())
    assert data["provenance"]["argv"][:4] == ["vergecal", "calibrate", "underwater", "--air"]
    air = json.loads(state.air_calib.read_text(encoding="utf-8"))
    assert data["T"] == pytest.approx(air["T"], abs=1e-12)  # every method keeps the extrinsics
    assert data["baseline_m"] == pytest.approx(air["baseline_m"], abs=1e-12)


def test_scale_details(state: RigState) -> None:
    data, air = state.json_of("scale"), json.loads(state.air_calib.read_text(encoding="utf-8"))
    assert data["underwater"] == {"method": "scale", "n_water": 1.333}
    for side in ("left", "right"):
        K, K_air = np.array(data[side]["K"]), np.array(air[side]["K"])
        assert K[0, 0] == pytest.approx(1.333 * K_air[0, 0]) and K[1, 1] == pytest.approx(
            1.333 * K_air[1, 1]
        )
        assert K[:2, 2] == pytest.approx(K_air[:2, 2]) and data[side]["dist"] == air[side]["dist"]


def test_maris_details(state: RigState) -> None:
    details = state.json_of("maris")["underwater"]
    assert details["search"] == "fast" and details["pair_count"] == 3
    assert 0.0 <= details["dk1"] <= 0.3 and 0.0 <= details["dk2"] <= 0.3
    assert details["j_best_m"] < details["j_zero_m"]  # the correction straightens the pipes
    assert details["evaluations"] < 51 * 51 and details["n_water"] == 1.333
    assert "model" not in details


def test_refractive_details(state: RigState) -> None:
    data = state.json_of("refractive")
    details, port = data["underwater"], state.water.truth["rig"]["port"]
    assert details["board"] == {"cols": 9, "rows": 6, "square_m": 0.072}  # from the air file
    assert len(details["views_used"]) == len(state.water.truth["views"])
    for side in ("left", "right"):
        fit = details[side]
        assert abs(fit["distance_m"] - port["distance_m"]) < 3 * fit["distance_sigma_m"]
        assert fit["rms_px"] < fit["pinhole_rms_px"]  # exact rays beat the paraxial pinhole
        assert data[side]["port"]["distance_m"] == fit["distance_m"]
        assert data[side]["port"]["thickness_m"] == port["thickness_m"]


def _bar_pixel(state: RigState) -> tuple[str, float]:
    """The tank-in-water pixel of bar_left's reference point and the true range there."""
    bar = next(o for o in state.tank.truth["views"][0]["objects"] if o["name"] == "bar_left")
    point = np.array(bar["position_m"])
    ((x, y),) = true_pixels(state.tank.truth, "left", point[None])
    return f"{x:.2f},{y:.2f}", surface_range(bar, point)


@pytest.mark.parametrize("method", UNDERWATER)
def test_measure_reads_the_file(state: RigState, method: str) -> None:
    pixel, expected = _bar_pixel(state)
    left, right = state.tank.image_paths()
    done = run_vergecal(
        "measure",
        "--calib",
        state.files[method],
        "--left",
        left,
        "--right",
        right,
        "--pixel",
        pixel,
        "--json",
    )
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    if method == "refractive":
        assert out["range_m"] == pytest.approx(expected, rel=0.02)
    else:
        assert out["range_m"] == pytest.approx(expected, rel=0.05)  # it runs; roughly right


FIGURES = {
    "scale": ["scale: water calibration, 646x482", "rectified focal", "baseline 0.2", "x 1.333"],
    "maris": ["maris: water calibration", "dK1 +", "dK2 +", "J ", "evaluated, 3 pairs"],
    "refractive": [
        "refractive: water calibration",
        "left port distance",
        "right port distance",
        "reprojection",
        "12 views",
        "in-air extrinsics vs water views",
    ],
}


@pytest.mark.parametrize("method", UNDERWATER)
def test_text_output_names_the_key_figures(state: RigState, method: str) -> None:
    pairs = {"maris": state.pipes.folder, "refractive": state.water.folder}
    extra: list[str | Path] = ["--pairs", pairs[method]] if method in pairs else []
    if method == "refractive":
        extra += ["--cache", state.work / "water_corners"]  # the JSON run's corners
    done = underwater("--air", state.air_calib, "--method", method, *extra)
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
    for figure in FIGURES[method]:
        assert figure in done.stdout, done.stdout
    assert "wrote" not in done.stdout


# ----------------------------------------------------------------------------- bad input


def _copy(source: Path, folder: Path) -> Path:
    shutil.copytree(source, folder)
    return folder


def _corrupt(path: Path) -> None:
    path.write_bytes(b"\x89PNG\r\n\x1a\n truncated")


def _small_mask(state: RigState, path: Path) -> Path:
    labels = read_image(state.pipes.folder / "masks" / "0001.png", cv2.IMREAD_UNCHANGED)
    cv2.imwrite(str(path), cv2.resize(labels, (320, 240), interpolation=cv2.INTER_NEAREST))
    return path


def _bad(state: RigState, tmp: Path, case: str) -> list[str | Path]:
    air: list[str | Path] = ["--air", state.air_calib]
    pipes: list[str | Path] = [*air, "--method", "maris", "--pairs", state.pipes.folder]
    if case == "air missing":
        return ["--air", tmp / "nowhere.json", "--method", "scale"]
    if case == "air not JSON":
        (tmp / "air.json").write_text("{", encoding="utf-8")
        return ["--air", tmp / "air.json", "--method", "scale"]
    if case == "air is a verged model":
        return ["--air", write_verged_model(tmp / "model.json"), "--method", "scale"]
    if case == "air is a distance curve":
        curve = {"kind": "distance_curve", "model": "z = a * d^b", "a": 13170.0, "b": -1.035}
        (tmp / "curve.json").write_text(json.dumps(curve), encoding="utf-8")
        return ["--air", tmp / "curve.json", "--method", "scale"]
    if case == "air is a water calibration":
        return ["--air", state.files["chessboard"], "--method", "scale"]
    if case == "air is already refractive":
        return ["--air", state.files["refractive"], "--method", "refractive", "--pairs", tmp]
    if case == "refractive file labelled air":
        data = json.loads(state.files["refractive"].read_text(encoding="utf-8"))
        (tmp / "air.json").write_text(json.dumps({**data, "medium": "air"}), encoding="utf-8")
        return ["--air", tmp / "air.json", "--method", "scale"]
    if case == "scale with pairs":
        return [*air, "--method", "scale", "--pairs", state.pipes.folder]
    if case == "maris without pairs":
        return [*air, "--method", "maris"]
    if case == "refractive without pairs":
        return [*air, "--method", "refractive"]
    if case == "mask with scale":
        return [*air, "--method", "scale", "--mask", state.pipes.folder / "masks" / "0001.png"]
    if case == "mask with refractive":
        mask = state.pipes.folder / "masks" / "0001.png"
        return [*air, "--method", "refractive", "--pairs", state.water.folder, "--mask", mask]
    if case == "unmatched names":
        folder = _copy(state.pipes.folder, tmp / "pipes")
        (folder / "right" / "0002.png").rename(folder / "right" / "0009.png")
        return [*air, "--method", "maris", "--pairs", folder]
    if case == "corrupt pipe image":
        folder = _copy(state.pipes.folder, tmp / "pipes")
        _corrupt(folder / "right" / "0002.png")
        return [*air, "--method", "maris", "--pairs", folder]
    if case == "corrupt chessboard image":
        folder = _copy(state.water.folder, tmp / "water")
        _corrupt(folder / "left" / "0003.png")
        return [*air, "--method", "refractive", "--pairs", folder]
    if case == "board never found":
        return [*air, "--method", "refractive", "--pairs", state.pipes.folder]
    if case == "mask of the wrong size":
        return [*pipes, "--mask", _small_mask(state, tmp / "mask.png")]
    if case == "pair mask of the wrong size":
        folder = _copy(state.pipes.folder, tmp / "pipes")
        _small_mask(state, folder / "masks" / "0002.png")
        return [*air, "--method", "maris", "--pairs", folder]
    if case == "n-water 3":
        return [*air, "--method", "scale", "--n-water", "3"]
    if case == "range 5,1":
        return [*pipes, "--range", "5,1"]
    if case == "board without square":
        return [*air, "--method", "refractive", "--pairs", state.water.folder, "--board", "9x6"]
    raise AssertionError(case)


@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("air missing", "does not exist"),
        ("air not JSON", "is not valid JSON"),
        ("air is a verged model", "'verged_model'"),
        ("air is a distance curve", "'distance_curve'"),
        ("air is a water calibration", "is a water calibration; give an in-air one"),
        ("air is already refractive", "is a water calibration; give an in-air one"),
        ("refractive file labelled air", "a 'refractive' calibration is for water"),
        ("scale with pairs", "--method scale takes no --pairs"),
        ("maris without pairs", "--method maris needs --pairs DIR"),
        ("refractive without pairs", "--method refractive needs --pairs DIR"),
        ("mask with scale", "takes no --pairs or --mask"),
        ("mask with refractive", "--mask is for --method maris"),
        ("unmatched names", "without a partner of the same name"),
        ("corrupt pipe image", "0002.png"),
        ("corrupt chessboard image", "0003.png"),
        ("board never found", "need 3 or more"),
        ("mask of the wrong size", "is 320x240, the calibration is 646x482"),
        ("pair mask of the wrong size", "is 320x240, the calibration is 646x482"),
        ("n-water 3", "--n-water must be in (1, 2)"),
        ("range 5,1", "--range must be 0 < MIN < MAX"),
        ("board without square", "give --board and --square together"),
    ],
)
def test_bad_input_is_one_line_and_writes_nothing(
    state: RigState, tmp_path: Path, case: str, message: str
) -> None:
    out = tmp_path / "water.json"
    done = underwater(*_bad(state, tmp_path, case), "--out", out, "--json")
    assert_one_line_error(done, message)
    assert not out.exists() and not list(tmp_path.glob(".water.json*"))
