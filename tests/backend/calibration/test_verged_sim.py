"""Ground truth: the verged model on the simulated loose mount in air (rendered once per session).

Four verge positions (S = -3..0, 8 half-size views each, 9x6 board of 72 mm squares), the
intrinsics from the 20-view air calibration of ``conftest.sim_air`` kept fixed at every position.
The mount draws a new slop (uniform +-0.3 degrees per camera) at every move, which no function of
S can predict: that is the loose-mount error the study saw.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from backend.calibration import StereoCalibration, calibrate_stereo
from backend.calibration.verged import VergedModel, compare, fit_verged
from hw.sim import Board, capture
from tests.backend.calibration.conftest import SIM_BOARD, SIM_SCALE, SIM_SQUARE_M, detect

pytestmark = pytest.mark.slow  # renders 4 x 8 pairs (plus the shared air set)

POSITIONS = (-3, -2, -1, 0)
VIEWS = 8
VERGECAL = Path(sys.executable).with_name("vergecal")
Captures = dict[int, tuple[Path, dict[str, Any]]]


@pytest.fixture(scope="session")
def verged_captures(tmp_path_factory: pytest.TempPathFactory) -> Captures:
    """verge steps -> (pairs folder, truth) of each position."""
    out = {}
    for k, steps in enumerate(POSITIONS):
        folder = tmp_path_factory.mktemp(f"verged_{steps}")
        capture(
            folder,
            pairs=VIEWS,
            medium="air",
            verge_steps=steps,
            seed=10 + k,
            image_scale=SIM_SCALE,
            board=Board(cols=9, rows=6, square_m=SIM_SQUARE_M, margin_m=SIM_SQUARE_M),
        )
        out[steps] = (folder, json.loads((folder / "truth.json").read_text()))
    return out


@pytest.fixture(scope="session")
def intrinsics(sim_air: tuple[Path, dict[str, Any]]) -> StereoCalibration:
    return calibrate_stereo(detect(sim_air[0], SIM_BOARD), SIM_BOARD, medium="air")


@pytest.fixture(scope="session")
def per_position(
    verged_captures: Captures, intrinsics: StereoCalibration
) -> dict[int, StereoCalibration]:
    fixed = (intrinsics.left, intrinsics.right)
    return {
        s: calibrate_stereo(detect(folder, SIM_BOARD), SIM_BOARD, intrinsics=fixed)
        for s, (folder, _) in verged_captures.items()
    }


@pytest.fixture(scope="session")
def model(per_position: dict[int, StereoCalibration]) -> VergedModel:
    return fit_verged(sorted(per_position.items()))


def _truth(truth: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(truth["R"]), np.asarray(truth["T"])


def test_fixed_intrinsics_are_kept(
    per_position: dict[int, StereoCalibration], intrinsics: StereoCalibration
) -> None:
    for calib in per_position.values():
        assert np.array_equal(calib.left.K, intrinsics.left.K)
        assert np.array_equal(calib.right.dist, intrinsics.right.dist)
        assert len(calib.views_used) >= VIEWS - 1 and calib.rms_px < 0.2


def test_prediction_at_a_calibrated_position_against_truth(
    model: VergedModel,
    per_position: dict[int, StereoCalibration],
    verged_captures: Captures,
) -> None:
    report = {}
    for s, (_, truth) in verged_captures.items():
        p = model.predict(s)
        predicted = compare(p.R_right_left, p.T_right_left, *_truth(truth))
        calib = per_position[s]
        chessboard = compare(calib.R_right_left, calib.T_right_left, *_truth(truth))
        report[s] = (predicted, chessboard)
        print(
            f"S={s}: model yaw {predicted.angles_deg[0]:+.3f} deg, T {predicted.T_mm} mm, "
            f"range {[round(r.percent, 2) for r in predicted.range_error]} %; chessboard yaw "
            f"{chessboard.angles_deg[0]:+.3f} deg, T {chessboard.T_mm} mm, range "
            f"{[round(r.percent, 2) for r in chessboard.range_error]} %"
        )
        assert abs(chessboard.angles_deg[0]) < 0.05
        assert max(abs(v) for v in chessboard.T_mm) < 2.0
        assert abs(predicted.angles_deg[0]) < YAW_BOUND_DEG
        assert max(abs(v) for v in predicted.T_mm) < T_BOUND_MM
    print("fit residuals (deg, mm):", np.round(model.residuals, 3).tolist())
    worst_model = max(r.percent for p, _ in report.values() for r in p.range_error)
    worst_chessboard = max(r.percent for _, c in report.values() for r in c.range_error)
    assert worst_chessboard < 0.6 and worst_chessboard < worst_model < 5.0


# measured (seeds 10-13): model vs truth |yaw| 0.04-0.20 deg, T within 0.92 mm; chessboard 0.02
# deg, 0.7 mm; range error at 1/2/3 m up to 1.3/2.6/3.8 % (model) vs 0.2/0.3/0.4 % (chessboard)
YAW_BOUND_DEG = 0.3
T_BOUND_MM = 1.5


def test_cross_validation_against_chessboard(
    model: VergedModel, per_position: dict[int, StereoCalibration], verged_captures: Captures
) -> None:
    for fold in model.cross_validation:
        c = fold.comparison
        truth = verged_captures[fold.verge_steps][1]
        calib = per_position[fold.verge_steps]
        chessboard = compare(calib.R_right_left, calib.T_right_left, *_truth(truth))
        print(
            f"held out {fold.verge_steps} (extrapolated {fold.extrapolated}): yaw "
            f"{c.angles_deg[0]:+.3f} pitch {c.angles_deg[1]:+.3f} roll {c.angles_deg[2]:+.3f} "
            f"deg, T {np.round(c.T_mm, 2).tolist()} mm, range "
            f"{[round(r.percent, 2) for r in c.range_error]} % vs chessboard "
            f"{[round(r.percent, 2) for r in chessboard.range_error]} %"
        )
        assert len(c.range_error) == 3
        # measured: held-out yaw 0.41 deg inside (2.7/5.2/7.8 % at 1/2/3 m), 1.24 deg at the
        # extrapolated ends (8/16/23 %); chessboard at most 0.43 %
        bound = 1.6 if fold.extrapolated else 0.6
        assert abs(c.angles_deg[0]) < bound
        assert max(r.percent for r in chessboard.range_error) < min(
            r.percent for r in c.range_error
        )


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(VERGECAL), "calibrate", "verged", *args], capture_output=True, text=True, check=False
    )


def test_cli_fit_and_predict(
    model: VergedModel, intrinsics: StereoCalibration, verged_captures: Captures, tmp_path: Path
) -> None:
    calib = tmp_path / "intrinsics.json"
    calib.write_text(intrinsics.to_json())
    out = tmp_path / "model.json"
    positions = [f"--position={s}={folder}" for s, (folder, _) in verged_captures.items()]
    fit = _cli(
        "--intrinsics", str(calib), *positions, "--board", "9x6", "--square", "0.072",
        "--out", str(out), "--json",
    )  # fmt: skip
    assert fit.returncode == 0, fit.stderr
    data = json.loads(fit.stdout)
    assert data["kind"] == "verged_model" and data["positions"] == list(POSITIONS)
    assert json.loads(out.read_text())["coefficients"] == data["coefficients"]
    assert np.asarray(data["coefficients"]["yaw"]) == pytest.approx(model.coefficients[0])
    assert len(data["cross_validation"]) == 4 and len(data["provenance"]["positions"]) == 4
    predicted = tmp_path / "predicted.json"
    run = _cli("--model", str(out), "--predict", "-2", "--out", str(predicted), "--json")
    assert run.returncode == 0, run.stderr
    stereo = json.loads(run.stdout)
    assert stereo["kind"] == "stereo" and stereo["verge_steps"] == -2
    assert np.asarray(stereo["T"]) == pytest.approx(model.predict(-2).T_right_left, abs=1e-12)
    assert json.loads(predicted.read_text())["R"] == stereo["R"]
    text = _cli("--model", str(out), "--predict", "-1.5")
    assert text.returncode == 0 and "predicted by the verged model at S=-1.5" in text.stdout


def test_measure_with_the_predicted_calibration(
    model: VergedModel,
    per_position: dict[int, StereoCalibration],
    verged_captures: Captures,
    tmp_path: Path,
) -> None:
    """``vergecal measure`` on the tank scene at S = -2, same session seed as that position's
    chessboard capture (so the same slop): model prediction vs the chessboard calibration."""
    import cv2

    from backend.calibration.verged import predicted_calibration

    steps = -2
    seed = 10 + POSITIONS.index(steps)
    scene = tmp_path / "scene"
    capture(scene, target="scene", pairs=1, medium="air", verge_steps=steps, seed=seed,
            image_scale=SIM_SCALE)  # fmt: skip
    truth = json.loads((scene / "truth.json").read_text())
    assert truth["T"] == verged_captures[steps][1]["T"]  # the same mount slop
    files = {"chessboard": tmp_path / "cb.json", "model": tmp_path / "model.json"}
    files["chessboard"].write_text(per_position[steps].to_json())
    files["model"].write_text(json.dumps(predicted_calibration(model, steps)))
    K, dist = np.asarray(truth["left"]["K"]), np.asarray(truth["left"]["dist"])
    errors: dict[str, list[float]] = {"chessboard": [], "model": []}
    for obj in truth["views"][0]["objects"]:
        if obj["name"] not in ("bar_left", "pvc_pipe", "bar_far"):
            continue
        centre = np.asarray(obj["position_m"])
        half = obj.get("width_m", 2.0 * obj.get("radius_m", 0.0)) / 2.0
        surface = centre - half * centre / np.linalg.norm(centre)  # the side facing the cameras
        pixel = cv2.projectPoints(surface.reshape(1, 3), np.zeros(3), np.zeros(3), K, dist)[0]
        x, y = pixel.ravel()
        for name, path in files.items():
            run = subprocess.run(
                [str(VERGECAL), "measure", "--calib", str(path), "--left",
                 str(scene / "left/0001.png"), "--right", str(scene / "right/0001.png"),
                 "--pixel", f"{x:.1f},{y:.1f}", "--json"],
                capture_output=True, text=True, check=False,
            )  # fmt: skip
            assert run.returncode == 0, run.stderr
            true_range = float(np.linalg.norm(surface))
            errors[name].append(100.0 * (json.loads(run.stdout)["range_m"] / true_range - 1.0))
    print("range error % (bar 1.1 m, pipe 2.7 m, bar 3.1 m):", errors)
    # measured: chessboard +0.1 / +0.3 / +0.3 %, model +1.4 / +2.9 / +3.6 %
    assert max(map(abs, errors["chessboard"])) < 1.0
    assert all(abs(m) > abs(c) for m, c in zip(errors["model"], errors["chessboard"], strict=True))
    assert max(map(abs, errors["model"])) < 5.0


def test_verged_in_water_with_the_ports_of_one_refractive_calibration(
    model: VergedModel,
    intrinsics: StereoCalibration,
    per_position: dict[int, StereoCalibration],
    sim_water: tuple[Path, dict[str, Any]],
    tmp_path: Path,
) -> None:
    """Water at S = -2 without a board there: the ports fitted once at S = 0 (in-water chessboard
    views, ``calibrate_refractive``) put behind the verged model's in-air prediction for S = -2,
    against the same ports behind S = -2's own (in-air) chessboard calibration."""
    import cv2

    from backend.calibration.accuracy import check_ranges
    from backend.calibration.refractive import calibrate_refractive, with_ports
    from backend.calibration.verged import predicted_calibration
    from backend.stereo import stereo_model_from_dict

    air = stereo_model_from_dict(intrinsics.to_dict())
    ports = calibrate_refractive(air, detect(sim_water[0], SIM_BOARD), SIM_BOARD).model
    steps = -2
    scene = tmp_path / "scene"
    capture(scene, target="scene", pairs=1, medium="water", verge_steps=steps,
            seed=10 + POSITIONS.index(steps), image_scale=SIM_SCALE)  # fmt: skip
    truth = json.loads((scene / "truth.json").read_text())
    left, right = (cv2.imread(str(scene / f"{side}/0001.png")) for side in ("left", "right"))
    worst = {}
    for name, in_air in (
        ("chessboard", stereo_model_from_dict(per_position[steps].to_dict())),
        ("model", stereo_model_from_dict(predicted_calibration(model, steps))),
    ):
        checks = check_ranges(with_ports(in_air, ports), left, right, truth)
        errors = [c.error_percent for c in checks]
        assert all(e is not None for e in errors), [c.note for c in checks]
        worst[name] = max(abs(e) for e in errors if e is not None)
        print(name, [(c.name, c.where, round(c.error_percent or 0.0, 2)) for c in checks])
    print("worst |range error| % in water at S = -2:", worst)
    # measured: chessboard + ports 0.6 %, model + ports 4.4 % (the loose mount's slop)
    assert worst["chessboard"] < 2.0
    assert worst["chessboard"] < worst["model"] < 8.0
