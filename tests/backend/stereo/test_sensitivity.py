"""Sensitivity formulas against pinhole triangulation, and the recommended verge position."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from backend.stereo.model import CameraIntrinsics, StereoModel
from backend.stereo.rectify import rectification
from backend.stereo.sensitivity import (
    STUDY_DZ_DB_PER_CM,
    STUDY_DZ_DYAW_PER_DEG,
    ErrorRow,
    ErrorTableError,
    RecommendationError,
    SensitivityError,
    load_error_table,
    recommend_verge,
    sensitivity,
)
from hw.sim.geometry import rot_y

FOCAL_PX = 1625.0
K = ((FOCAL_PX, 0.0, 646.0), (0.0, FOCAL_PX, 482.0), (0.0, 0.0, 1.0))
DISTANCES = (0.5, 1.0, 2.0, 3.0, 5.0)
PARALLEL = (np.eye(3), np.array([-0.29, 0.0, 0.0]))
VERGED = (rot_y(math.radians(10.0)), np.array([-0.285, 0.0, 0.02]))
"""Converged by 10 degrees (the pivot offset moves the right camera forward)."""


def model_of(R: np.ndarray, T: np.ndarray) -> StereoModel:
    """The tank rig's full-size pinhole pair without distortion, with extrinsics R, T."""
    camera = CameraIntrinsics(K=K, dist=(0.0,) * 5, rms_px=0.0)
    rotation = tuple(tuple(float(v) for v in row) for row in R)
    return StereoModel((1292, 964), camera, camera, rotation, (T[0], T[1], T[2]), "air")


def measured_point(
    R_cal: np.ndarray, T_cal: np.ndarray, R_rig: np.ndarray, T_rig: np.ndarray, X: np.ndarray
) -> np.ndarray:
    """(3,) the point X (left frame) as a calibration (R_cal, T_cal) triangulates it, metres.

    X is projected by the true rig (R_rig, T_rig) into both cameras, then triangulated (DLT)
    with the calibration's projection matrices.
    """
    Ka = np.array(K)
    left = Ka @ X
    right = Ka @ (R_rig @ X + T_rig)
    P1 = Ka @ np.hstack([np.eye(3), np.zeros((3, 1))])
    P2 = Ka @ np.hstack([R_cal, T_cal.reshape(3, 1)])
    Xh = cv2.triangulatePoints(
        P1, P2, (left[:2] / left[2])[:, None], (right[:2] / right[2])[:, None]
    )
    return (Xh[:3] / Xh[3]).ravel()


def rectified_depth(model: StereoModel, X: np.ndarray, *, extra_disparity: float) -> float:
    """Left-frame depth of X triangulated in the rectified pair with its disparity changed.

    The rectified pair is parallel: ``Z_r = f B / d`` and ``((x - c_x) Z_r / f, ..., Z_r)`` in the
    rectified left frame, rotated back by ``R1^T``.
    """
    rect = rectification(model)
    X_rect = np.append(rect.R1 @ X, 1.0)  # P1 and P2 both take rectified left-frame points
    xl, xr = rect.P1 @ X_rect, rect.P2 @ X_rect
    (x, y), x_right = xl[:2] / xl[2], xr[0] / xr[2]
    f, cx, cy = rect.focal_px, rect.P1[0, 2], rect.P1[1, 2]
    z = f * rect.baseline_m / (x - x_right + extra_disparity)
    return float((rect.R1.T @ np.array([(x - cx) * z / f, (y - cy) * z / f, z]))[2])


@pytest.mark.parametrize(
    ("name", "rig", "tolerance"), [("parallel", PARALLEL, 1e-4), ("verged", VERGED, 0.06)]
)
def test_derivatives_match_triangulation(
    name: str, rig: tuple[np.ndarray, np.ndarray], tolerance: float
) -> None:
    """Calibration off by tiny dB, dyaw, or a disparity change: the depth moves as the formulas say.

    Exact (1e-4) for the parallel rig; the verged rig's rectified frame is turned by ~5 degrees
    from the left camera's, so depths along the left axis follow the formulas to a few percent
    (measured: yaw 5.5 % at 0.5 m down to 0.05 % at 5 m, disparity under 0.6 %).
    """
    R, T = rig
    model = model_of(R, T)
    table = sensitivity(model, DISTANCES)
    h = 1e-6
    for row in table.rows:
        X = np.array([0.0, 0.0, row.distance_m])
        z0 = measured_point(R, T, R, T, X)[2]
        assert z0 == pytest.approx(row.distance_m, rel=1e-9)
        longer = T * (1.0 + h / np.linalg.norm(T))  # the calibration's baseline h too long
        dz_db = (measured_point(R, longer, R, T, X)[2] - z0) / h
        dz_dyaw = (measured_point(rot_y(h) @ R, T, R, T, X)[2] - z0) / h
        z_rect = rectified_depth(model, X, extra_disparity=0.0)
        dz_dd = (rectified_depth(model, X, extra_disparity=1e-3) - z_rect) / 1e-3
        print(
            f"{name} Z {row.distance_m}: dZ/dB {dz_db:.4f} vs {row.dz_db:.4f}, dZ/dyaw "
            f"{dz_dyaw:.3f} vs {math.degrees(row.dz_dyaw_per_deg):.3f} per rad, dZ/dd "
            f"{dz_dd:.6f} vs {row.dz_ddisparity_per_px:.6f} per px"
        )
        assert dz_db == pytest.approx(row.dz_db, rel=max(tolerance, 1e-4))
        assert dz_dyaw == pytest.approx(math.degrees(row.dz_dyaw_per_deg), rel=tolerance)
        assert dz_dd == pytest.approx(row.dz_ddisparity_per_px, rel=max(tolerance / 10, 1e-4))


def test_the_listed_errors_are_first_order_of_real_ones() -> None:
    """1 mm of baseline and 0.1 degree of yaw: triangulated errors within 3.5 % of the table's."""
    R, T = PARALLEL
    table = sensitivity(model_of(R, T), DISTANCES)
    assert table.focal_px == pytest.approx(FOCAL_PX) and table.baseline_m == pytest.approx(0.29)
    for row in table.rows:
        z = row.distance_m
        X = np.array([0.0, 0.0, z])
        assert row.dz_db == pytest.approx(z / 0.29)
        assert row.dz_db_per_cm == pytest.approx(0.01 * z / 0.29)
        assert row.dz_dyaw_per_deg == pytest.approx(-math.radians(1.0) * z * z / 0.29)
        assert row.from_disparity_m == pytest.approx(-z * z / (FOCAL_PX * 0.29))
        assert row.study_dz_db_per_cm == pytest.approx(STUDY_DZ_DB_PER_CM * z / 0.29)
        assert row.study_dz_dyaw_per_deg == pytest.approx(STUDY_DZ_DYAW_PER_DEG * z * z / 0.29)
        longer = T * (1.0 + 0.001 / 0.29)
        assert measured_point(R, longer, R, T, X)[2] - z == pytest.approx(
            row.from_baseline_m, rel=1e-3
        )
        yawed = rot_y(math.radians(0.1)) @ R
        assert measured_point(yawed, T, R, T, X)[2] - z == pytest.approx(row.from_yaw_m, rel=0.035)


def test_to_dict_and_bad_distances() -> None:
    table = sensitivity(model_of(*PARALLEL), [2.0])
    out = json.loads(json.dumps(table.to_dict()))
    assert out["baseline_m"] == pytest.approx(0.29) and out["medium"] == "air"
    (row,) = out["rows"]
    assert row["from_1mm_baseline_pct"] == pytest.approx(100 * 0.001 / 0.29)
    assert row["from_0.1deg_yaw_pct"] == pytest.approx(-100 * math.radians(0.1) * 2.0 / 0.29)
    for bad in ([], [0.0], [-1.0], [math.nan], [math.inf]):
        with pytest.raises(SensitivityError):
            sensitivity(model_of(*PARALLEL), bad)
    backwards = model_of(np.eye(3), np.array([0.29, 0.0, 0.0]))  # right camera on the left
    with pytest.raises(SensitivityError, match="right camera"):
        sensitivity(backwards, [1.0])


# -- the recommended verge position ------------------------------------------------------------

TABLE = (
    ErrorRow(0, 1.0, 1.0),
    ErrorRow(0, 2.0, 3.0),
    ErrorRow(0, 3.0, 6.0),
    ErrorRow(-2, 1.0, -0.5),
    ErrorRow(-2, 2.0, 0.8),
    ErrorRow(-2, 3.0, 2.4),
    ErrorRow(-4, 0.6, 0.2),
    ErrorRow(-4, 1.5, -1.2),
    ErrorRow(2, 2.5, 0.1),
)


def test_recommends_the_smallest_interpolated_error() -> None:
    rec = recommend_verge(TABLE, 1.25)
    # at 1.25 m: 0 -> 1.5 %, -2 -> -0.175 %, -4 -> -0.733 %; +2 was measured at 2.5 m only
    assert rec.verge_steps == -2
    assert rec.best.error_percent == pytest.approx(-0.5 + 0.25 * 1.3)
    assert rec.best.rows == (TABLE[3], TABLE[4])
    assert rec.runner_up is not None and rec.runner_up.verge_steps == -4
    assert rec.runner_up.error_percent == pytest.approx(0.2 + (0.65 / 0.9) * -1.4)
    assert rec.refused == ((2, "measured only at 2.5 m; not extrapolated"),)
    out = json.loads(json.dumps(rec.to_dict()))
    assert out["verge_steps"] == -2 and out["runner_up"]["verge_steps"] == -4
    assert out["best"]["expected_abs_error_percent"] == pytest.approx(0.175)


def test_a_measured_distance_is_used_as_is() -> None:
    rec = recommend_verge(TABLE, 2.5)
    assert rec.verge_steps == 2 and rec.best.error_percent == 0.1 and rec.best.rows == (TABLE[8],)
    assert rec.runner_up is not None and rec.runner_up.verge_steps == -2
    assert [s for s, _ in rec.refused] == [-4]
    assert rec.refused[0][1] == "measured only at 0.6-1.5 m; not extrapolated"


def test_only_one_position_covers_the_distance() -> None:
    rec = recommend_verge(TABLE, 0.8)
    assert rec.verge_steps == -4 and rec.runner_up is None
    assert {s for s, _ in rec.refused} == {-2, 0, 2}


def test_refuses_to_extrapolate() -> None:
    with pytest.raises(RecommendationError, match="no verge position was measured around 4 m"):
        recommend_verge(TABLE, 4.0)
    with pytest.raises(RecommendationError, match="> 0"):
        recommend_verge(TABLE, 0.0)
    with pytest.raises(ErrorTableError, match="no rows"):
        recommend_verge((), 1.0)
    with pytest.raises(ErrorTableError, match="appears twice"):
        recommend_verge((*TABLE, ErrorRow(0, 2.0, 1.0)), 1.0)


VERGED_MODEL_TABLE = """verge_steps,distance_m,range_error_percent
-3,1,0.21
-3,2,0.48
-3,3,0.74
-2,1,1.31
-2,2,2.56
-2,3,3.81
-1,1,1.11
-1,2,2.22
-1,3,3.32
0,1,0.45
0,2,0.81
0,3,1.17
"""
"""The verged model's range errors vs truth on the simulated loose mount (docs/calibration.md)."""


def test_worked_example_from_the_verged_model(tmp_path: Path) -> None:
    rows = load_error_table(write(tmp_path, VERGED_MODEL_TABLE))
    rec = recommend_verge(rows, 2.5)
    assert rec.verge_steps == -3 and rec.best.error_percent == pytest.approx(0.61)
    assert rec.runner_up is not None and rec.runner_up.verge_steps == 0
    assert rec.runner_up.error_percent == pytest.approx(0.99)
    assert rec.refused == ()
    with pytest.raises(RecommendationError, match="refusing to extrapolate"):
        recommend_verge(rows, 3.2)


def write(tmp_path: Path, text: str, name: str = "errors.csv") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_load_error_table(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "\ufeffverge_steps, distance_m ,range_error_percent,note\n"
        "0,1.0,1.0,first\n\n-2,2.0,0.8,\n-2.0,1,-0.5,whole steps written as a float\n",
    )
    rows = load_error_table(path)
    assert [(r.verge_steps, r.distance_m, r.range_error_percent, r.line) for r in rows] == [
        (0, 1.0, 1.0, 2),
        (-2, 2.0, 0.8, 4),
        (-2, 1.0, -0.5, 5),
    ]
    assert recommend_verge(rows, 1.5).verge_steps == -2


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "missing column(s) verge_steps, distance_m, range_error_percent"),
        ("verge_steps,distance_m\n0,1\n", "missing column(s) range_error_percent"),
        ("verge_steps,distance_m,range_error_percent\n", "no rows"),
        ("verge_steps,distance_m,range_error_percent\nx,1,1\n", "line 2: verge_steps 'x' is not"),
        ("verge_steps,distance_m,range_error_percent\n1.5,1,1\n", "not a whole number of steps"),
        ("verge_steps,distance_m,range_error_percent\n0,far,1\n", "distance_m 'far' is not a"),
        ("verge_steps,distance_m,range_error_percent\n0,1\n", "range_error_percent '' is not"),
        ("verge_steps,distance_m,range_error_percent\n0,1,nan\n", "range_error_percent 'nan' is"),
        ("verge_steps,distance_m,range_error_percent\n0,-1,2\n", "line 2: distance_m must be > 0"),
        (
            "verge_steps,distance_m,range_error_percent\n0,1,2\n0,1.0,3\n",
            "line 3: verge 0 at 1 m appears twice (also line 2)",
        ),
    ],
)
def test_bad_error_tables(tmp_path: Path, text: str, message: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ErrorTableError) as info:
        load_error_table(path)
    assert message in str(info.value) and str(path) in str(info.value)
    assert "\n" not in str(info.value)


def test_unreadable_error_tables(tmp_path: Path) -> None:
    with pytest.raises(ErrorTableError, match="does not exist"):
        load_error_table(tmp_path / "missing.csv")
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(ErrorTableError, match="cannot read"):
        load_error_table(binary)
    with pytest.raises(ErrorTableError, match="cannot read"):
        load_error_table(tmp_path)
