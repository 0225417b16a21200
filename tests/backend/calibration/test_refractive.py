"""The port-distance fit on synthetic in-water corners (exact refractive projection + noise)."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from backend.calibration import ChessBoard
from backend.calibration.detect import Detection, PairDetection
from backend.calibration.refractive import RefractiveError, calibrate_refractive, with_ports
from backend.stereo import (
    CameraIntrinsics,
    FlatPort,
    StereoModel,
    rectification,
    stereo_model_to_dict,
    triangulate_rectified,
)
from backend.stereo.refraction import project_through_port

BOARD = ChessBoard(9, 6, 0.072)
SIZE = (646, 482)
TRUE_PORT = FlatPort(distance_m=0.03, thickness_m=0.008, n_glass=1.49, n_water=1.333)
VERGECAL = Path(sys.executable).with_name("vergecal")


def air_model() -> StereoModel:
    K = ((812.5, 0.0, 322.75), (0.0, 822.3, 240.75), (0.0, 0.0, 1.0))
    camera = CameraIntrinsics(K=K, dist=(-0.12, 0.05, 0.0, 0.0, 0.0), rms_px=0.1)
    R = cv2.Rodrigues(np.array([0.002, -0.01, 0.001]))[0]
    return StereoModel(
        image_size=SIZE,
        left=camera,
        right=camera,
        R_right_left=tuple(tuple(float(v) for v in row) for row in R),
        T_right_left=(-0.29, 0.001, 0.002),
        medium="air",
    )


def views(model: StereoModel, n: int = 12, noise_px: float = 0.1) -> list[PairDetection]:
    """Board views at 0.8-2 m seen whole by both cameras behind the true ports."""
    rng = np.random.default_rng(4)
    water = with_ports(model, _ported(model, TRUE_PORT))
    R, T = np.array(model.R_right_left), np.array(model.T_right_left)
    objects = BOARD.object_points().astype(np.float64)
    out: list[PairDetection] = []
    while len(out) < n:
        rvec = rng.normal(0.0, 0.35, 3) + np.array([np.pi, 0.0, 0.0])
        centre = np.array([rng.uniform(-0.2, 0.0), rng.uniform(-0.15, 0.0), rng.uniform(0.8, 2.0)])
        left_pts = objects @ cv2.Rodrigues(rvec)[0].T + centre
        corners = []
        for camera, pts in ((water.left, left_pts), (water.right, left_pts @ R.T + T)):
            px = project_through_port(camera, pts) + rng.normal(0.0, noise_px, (len(pts), 2))
            corners.append(px)
        if all(np.all((c > 2) & (c < np.array(SIZE) - 3)) for c in corners):
            name = f"{len(out):04d}"
            out.append(
                PairDetection(
                    name,
                    Detection(name, SIZE, corners[0].astype(np.float32).reshape(-1, 1, 2)),
                    Detection(name, SIZE, corners[1].astype(np.float32).reshape(-1, 1, 2)),
                )
            )
    return out


def _ported(model: StereoModel, port: FlatPort) -> StereoModel:
    return dataclasses.replace(
        model,
        medium="water",
        left=dataclasses.replace(model.left, port=port),
        right=dataclasses.replace(model.right, port=port),
    )


def test_fit_recovers_the_port_from_any_start() -> None:
    air = air_model()
    detections = views(air)
    fits = []
    for start in (0.005, 0.03, 0.08):
        result = calibrate_refractive(
            air, detections, BOARD, port=dataclasses.replace(TRUE_PORT, distance_m=start)
        )
        fits.append(result)
        for fit in (result.left, result.right):
            assert abs(fit.distance_m - 0.03) < max(3 * fit.distance_sigma_m, 0.002)
            # the noise (0.1 px per axis: 0.14 px per corner), nothing left over
            assert fit.rms_px == pytest.approx(0.1 * np.sqrt(2), rel=0.1)
            assert fit.pinhole_rms_px is not None and fit.pinhole_rms_px > 2 * fit.rms_px
        assert result.stereo_residual_mm < 6.0  # one camera's board depth: mm of noise at 1-2 m
    spread = np.ptp([f.left.distance_m for f in fits])
    assert spread < 0.1 * fits[0].left.distance_sigma_m  # converged to the same minimum


def test_moved_cameras_show_in_the_stereo_residual() -> None:
    """The water views come from the true rig; the air calibration's yaw is 1 degree off."""
    air = air_model()
    R = np.array(air.R_right_left) @ cv2.Rodrigues(np.array([0.0, np.radians(1.0), 0.0]))[0]
    moved = dataclasses.replace(air, R_right_left=tuple(tuple(float(v) for v in r) for r in R))
    good = calibrate_refractive(air, views(air), BOARD)
    bad = calibrate_refractive(moved, views(air), BOARD)
    assert bad.stereo_residual_deg > 0.8 and good.stereo_residual_deg < 0.2
    assert bad.stereo_residual_mm > 3 * good.stereo_residual_mm


def test_bad_inputs_are_refused() -> None:
    air = air_model()
    detections = views(air, n=3)
    with pytest.raises(RefractiveError, match="need 3 or more"):
        calibrate_refractive(air, detections[:2], BOARD)
    with pytest.raises(RefractiveError, match="already has ports"):
        calibrate_refractive(_ported(air, TRUE_PORT), detections, BOARD)
    small = dataclasses.replace(air, image_size=(320, 240))
    with pytest.raises(RefractiveError, match="water views are"):
        calibrate_refractive(small, detections, BOARD)
    with pytest.raises(RefractiveError, match="in-air calibration and a refractive one"):
        with_ports(air, air)
    with pytest.raises(RefractiveError, match="image sizes differ"):
        with_ports(small, _ported(air, TRUE_PORT))
    other = dataclasses.replace(air, left=dataclasses.replace(air.left, dist=(0.0,) * 5))
    with pytest.raises(RefractiveError, match="left camera's intrinsics differ"):
        with_ports(other, _ported(air, TRUE_PORT))


def test_vertical_refractive_pair_is_refused_and_bad_disparities_are_nan() -> None:
    water = _ported(air_model(), TRUE_PORT)
    vertical = dataclasses.replace(water, T_right_left=(-0.001, -0.29, 0.0))
    with pytest.raises(ValueError, match="horizontal pair"):
        rectification(vertical)
    points = triangulate_rectified(water, np.array([300.0, 300.0]), np.array([240.0] * 2),
                                   np.array([-5.0, 0.0]))  # fmt: skip
    assert np.isnan(points).all()


def test_port_from_refuses_options_it_would_ignore(tmp_path: Path) -> None:
    air, ports = tmp_path / "air.json", tmp_path / "ports.json"
    air.write_text(json.dumps(stereo_model_to_dict(air_model())))
    ports.write_text(json.dumps(stereo_model_to_dict(_ported(air_model(), TRUE_PORT))))
    base = [str(VERGECAL), "calibrate", "underwater", "--air", str(air), "--method", "refractive"]
    done = subprocess.run([*base, "--port-from", str(ports), "--n-water", "1.5"],
                          capture_output=True, text=True, check=False)  # fmt: skip
    assert done.returncode == 2 and "--n-water does not apply" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    out = tmp_path / "water.json"
    done = subprocess.run([*base, "--port-from", str(ports), "--out", str(out), "--json"],
                          capture_output=True, text=True, check=False)  # fmt: skip
    assert done.returncode == 0, done.stderr
    data = json.loads(out.read_text())
    assert data["model"] == "refractive" and data["underwater"]["n_water"] == 1.333
    assert data["left"]["port"]["distance_m"] == 0.03
    scale = subprocess.run([*base[:-1], "scale", "--n-water", "1.0"],
                           capture_output=True, text=True, check=False)  # fmt: skip
    assert scale.returncode == 2 and "(1, 2)" in scale.stderr
