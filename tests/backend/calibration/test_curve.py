"""The distance curve's pieces on synthetic images and points: target location, fit, manifest."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from backend.calibration.curve import (
    CurveError,
    CurvePoint,
    CurveSettings,
    DistanceCurve,
    SpotSettings,
    TargetSpot,
    fit_curve,
    locate_target,
    read_manifest,
)

SIZE = (200, 150)  # (w, h)
SUPER = 8  # sub-samples per pixel side of the drawn discs


def background(seed: int, size: tuple[int, int] = SIZE) -> np.ndarray:
    """(h, w) float64 textured background, 40-60 grey levels."""
    w, h = size
    return 40.0 + 20.0 * np.random.default_rng(seed).random((h, w))


def coverage(
    centre: tuple[float, float], radius: float, size: tuple[int, int] = SIZE
) -> np.ndarray:
    """(h, w) fraction of each pixel inside a disc (``SUPER`` x ``SUPER`` samples per pixel)."""
    w, h = size
    ys, xs = np.mgrid[0 : h * SUPER, 0 : w * SUPER]
    x = (xs + 0.5) / SUPER - 0.5
    y = (ys + 0.5) / SUPER - 0.5
    inside = (x - centre[0]) ** 2 + (y - centre[1]) ** 2 < radius**2
    return inside.reshape(h, SUPER, w, SUPER).mean(axis=(1, 3))


def exposed(values: np.ndarray, rng: np.random.Generator, noise: float = 1.0) -> np.ndarray:
    """Add Gaussian noise of ``noise`` grey levels, round, clip: uint8 BGR (3 equal channels)."""
    noisy = values + rng.normal(0.0, noise, values.shape)
    gray = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
    return np.repeat(gray[:, :, None], 3, axis=2)


def scene_pair(
    centre: tuple[float, float],
    radius: float,
    *,
    seed: int = 0,
    target: float = 150.0,
    size: tuple[int, int] = SIZE,
) -> tuple[np.ndarray, np.ndarray]:
    """(image with a uniform disc of grey ``target``, background alone), both uint8 BGR."""
    rng = np.random.default_rng(seed + 1000)
    scene = background(seed, size)
    cover = coverage(centre, radius, size)
    image = scene * (1.0 - cover) + target * cover
    return exposed(image, rng), exposed(scene, rng)


def test_centroid_is_sub_pixel_on_a_drawn_disc() -> None:
    rng = np.random.default_rng(7)
    errors = []
    for k in range(12):
        centre = (float(rng.uniform(40, 160)), float(rng.uniform(40, 110)))
        radius = float(rng.uniform(5, 25))
        image, empty = scene_pair(centre, radius, seed=k)
        spot = locate_target(image, empty)
        errors.append(math.dist(spot.centroid_px, centre))
        assert spot.area_px == pytest.approx(math.pi * radius**2, rel=0.15)
        assert not spot.touches_border and spot.blobs == 1
        assert 1.2 < spot.noise_dn < 1.8  # the per-channel difference of two 1-DN noises
    # measured: at most 0.022 px (radii 5-25 px on a 40-60 DN texture, 1 DN noise)
    assert max(errors) < 0.05, errors


def test_darker_target_grey_image_and_float_input() -> None:
    image, empty = scene_pair((80.3, 70.6), 12.0, target=5.0)
    for a, b in ((image, empty), (image[:, :, 0], empty[:, :, 0])):
        spot = locate_target(a, b)
        assert math.dist(spot.centroid_px, (80.3, 70.6)) < 0.05
    exact = locate_target(image.astype(np.float32), empty.astype(np.float32))
    assert exact.centroid_px == pytest.approx(locate_target(image, empty).centroid_px)


def test_largest_blob_wins_and_speckle_is_dropped() -> None:
    image, empty = scene_pair((60.0, 60.0), 15.0)
    small, _ = scene_pair((150.0, 100.0), 4.0)
    image = np.maximum(image, small)  # a second, smaller target
    image[10, 10] = 255  # single hot pixels: opened away
    image[140, 190] = 0
    spot = locate_target(image, empty)
    assert math.dist(spot.centroid_px, (60.0, 60.0)) < 0.1
    assert spot.blobs == 2


def test_a_target_cut_off_by_the_border_is_flagged() -> None:
    image, empty = scene_pair((3.0, 75.0), 10.0)
    spot = locate_target(image, empty)
    assert spot.touches_border and spot.bbox[0] == 0
    assert spot.centroid_px[0] > 3.0  # biased inward: why such points are left out
    inside = locate_target(*scene_pair((100.0, 75.0), 10.0))
    assert not inside.touches_border


def test_no_target_and_size_mismatch_are_curve_errors() -> None:
    _, empty = scene_pair((100.0, 75.0), 10.0)
    other = exposed(background(0), np.random.default_rng(99))
    with pytest.raises(CurveError, match="no target found"):
        locate_target(other, empty)
    with pytest.raises(CurveError, match="no target found"):
        locate_target(*scene_pair((100.0, 75.0), 1.5))  # under min_area_px
    with pytest.raises(CurveError, match="the image is 100x150 px but its background is 200x150"):
        locate_target(other[:, :100], empty)
    with pytest.raises(CurveError, match="channels"):
        locate_target(other[:, :, :2], empty)
    assert issubclass(CurveError, ValueError)


def test_threshold_follows_the_noise() -> None:
    quiet = locate_target(*scene_pair((100.0, 75.0), 10.0))
    rng = np.random.default_rng(3)
    scene = background(0)
    cover = coverage((100.0, 75.0), 10.0)
    noisy = locate_target(
        exposed(scene * (1 - cover) + 150 * cover, rng, 4.0), exposed(scene, rng, 4.0)
    )
    assert noisy.threshold_dn == pytest.approx(4 * quiet.threshold_dn, rel=0.2)
    clean = locate_target(*scene_pair((100.0, 75.0), 10.0), settings=SpotSettings(open_px=1))
    assert clean.centroid_px == pytest.approx(quiet.centroid_px, abs=0.02)


def spot(
    x: float, y: float, *, border: bool = False, size: tuple[int, int] = (646, 482)
) -> TargetSpot:
    """A located target at (x, y) without images."""
    return TargetSpot(
        (x, y), 300, (int(x) - 10, int(y) - 10, 20, 20), border, size, 9.0, 1.5, 60.0, 1
    )


def power_points(
    distances: list[float],
    *,
    a: float = 400.0,
    b: float = -1.03,
    noise_px: float = 0.0,
    seed: int = 0,
) -> list[CurvePoint]:
    """Points whose disparity follows z = a d^b exactly (plus Gaussian noise on x_R)."""
    rng = np.random.default_rng(seed)
    points = []
    for k, z in enumerate(distances):
        d = (z / a) ** (1.0 / b)
        x_left = 400.0
        x_right = x_left - d + rng.normal(0.0, noise_px)
        points.append(CurvePoint(f"row {k + 1}", z, spot(x_left, 240.0), spot(x_right, 240.5)))
    return points


def test_fit_recovers_an_exact_power_law() -> None:
    curve = fit_curve(power_points([0.8, 1.2, 1.7, 2.3, 2.9, 3.5]))
    assert curve.a == pytest.approx(400.0, rel=1e-9)
    assert curve.b == pytest.approx(-1.03, abs=1e-10)
    assert curve.rmse_m < 1e-9 and curve.max_error_percent < 1e-7
    assert curve.distance(np.array([(1.0 / 400.0) ** (1 / -1.03)]))[0] == pytest.approx(1.0)
    assert math.isnan(curve.distance(0.0)) and math.isnan(curve.distance(-3.0))
    assert isinstance(curve.distance(100.0), float)


def test_fit_with_noise_reports_honest_uncertainty() -> None:
    distances = list(np.linspace(0.8, 3.5, 12))
    estimates = [fit_curve(power_points(distances, noise_px=0.5, seed=s)) for s in range(40)]
    b = np.array([c.b for c in estimates])
    sigma = np.array([c.b_sigma for c in estimates])
    assert abs(b.mean() + 1.03) < 3 * b.std() / math.sqrt(len(b))
    assert 0.6 < np.median(sigma) / b.std() < 1.6  # the reported sigma is the real scatter
    curve = estimates[0]
    used = [p for p in curve.points if p.used]
    assert curve.rmse_m == pytest.approx(math.sqrt(np.mean([p.residual_m**2 for p in used])))
    assert curve.rmse_percent == pytest.approx(
        math.sqrt(np.mean([p.error_percent**2 for p in used]))
    )


def test_outside_points_are_left_out_and_reported() -> None:
    points = power_points([0.8, 1.2, 1.7, 2.3, 2.9, 3.5])
    cut = CurvePoint("row 7", 1.5, spot(5.0, 240.0, border=True), spot(2.0, 240.0))
    rows = CurvePoint("row 8", 2.0, spot(300.0, 200.0), spot(100.0, 240.0))
    curve = fit_curve([*points, cut, rows])
    assert [p.point.label for p in curve.outside_points] == ["row 7", "row 8"]
    assert curve.outside_points[0].outside == ("cut off by the left image border",)
    assert "rows differ by -40.0 px (over 9.6)" in curve.outside_points[1].outside[0]
    assert not any(p.used for p in curve.outside_points)
    assert curve.rmse_m < 1e-9  # the exact points alone
    assert curve.outside_points[0].error_percent > 100  # d = 3 px: far off, and reported
    assert curve.outside_rmse_percent is not None and curve.outside_rmse_percent > 100
    swapped = CurvePoint("row 7", 1.5, spot(2.0, 240.0, border=True), spot(5.0, 240.0))
    left_out = fit_curve([*points, swapped])  # not fitted: no prediction, no error
    assert math.isnan(left_out.points[-1].predicted_m)
    with pytest.raises(
        CurveError, match=re.escape("row 7: disparity x_L - x_R = -3.00 px is not positive")
    ):
        fit_curve([*points, swapped], include_outside=True)
    loose = fit_curve([*points, rows], settings=CurveSettings(max_row_difference=0.1))
    assert not loose.outside_points


def test_too_few_points() -> None:
    with pytest.raises(CurveError, match="at least 3 usable points at 2 or more distinct"):
        fit_curve(power_points([1.0, 2.0]))
    with pytest.raises(CurveError, match="got 3 at 1"):
        fit_curve(power_points([1.0, 1.0, 1.0]))
    points = power_points([1.0, 2.0])
    cut = CurvePoint("row 3", 1.5, spot(300.0, 240.0, border=True), spot(100.0, 240.0))
    with pytest.raises(CurveError, match="1 outside the common field of view left out"):
        fit_curve([*points, cut])
    three = fit_curve([*points, cut], include_outside=True)
    assert three.include_outside and three.outside_points[0].used
    assert math.isfinite(three.b_sigma)
    # two distinct distances, three points: fits, sigma from one degree of freedom
    assert math.isfinite(fit_curve(power_points([1.0, 2.0, 2.0])).b_sigma)


def test_json_round_trip() -> None:
    points = power_points([0.8, 1.2, 1.7, 2.3], noise_px=0.3)
    cut = CurvePoint("row 5", 1.5, spot(1.0, 240.0, border=True), spot(3.0, 240.0))
    curve = fit_curve([*points, cut], provenance={"argv": ["vergecal"]})
    data = json.loads(curve.to_json())
    assert data["kind"] == "distance_curve" and data["points_outside"] == 1
    assert data["points"][4]["predicted_m"] is None  # d <= 0: no prediction (null, not NaN)
    again = DistanceCurve.from_json(curve.to_json())
    assert again.to_dict() == data
    with pytest.raises(ValueError, match="not a distance curve"):
        DistanceCurve.from_json('{"kind": "stereo"}')
    with pytest.raises(ValueError, match="malformed distance curve"):
        DistanceCurve.from_json('{"kind": "distance_curve", "a": 1}')
    with pytest.raises(ValueError, match="malformed JSON"):
        DistanceCurve.from_json("{")


def write_manifest(folder: Path, text: str, files: tuple[str, ...] = ("a.png", "b.png")) -> Path:
    for name in files:
        (folder / name).write_bytes(b"x")
    path = folder / "points.csv"
    path.write_text(text)
    return path


def test_manifest_reads_paths_relative_to_it(tmp_path: Path) -> None:
    (tmp_path / "sub").mkdir()
    path = write_manifest(
        tmp_path,
        "left,right,distance_m,note\na.png,b.png,1.5,x\n\n sub/../a.png , b.png , 2e0 ,\n",
    )
    rows = read_manifest(path)
    assert [(r.row, r.distance_m) for r in rows] == [(1, 1.5), (2, 2.0)]  # blank lines skipped
    assert rows[0].left == tmp_path / "a.png" and rows[1].label == "row 2 (sub/../a.png)"


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("left,right\na.png,b.png\n", "columns left,right,distance_m (missing distance_m)"),
        ("", "missing left, right, distance_m"),
        ("left,right,distance_m\n", "no rows after the header"),
        ("left,right,distance_m\na.png,b.png,far\n", "row 1: distance_m must be a positive"),
        ("left,right,distance_m\na.png,b.png,1\na.png,b.png,-1\n", "row 2: distance_m must"),
        ("left,right,distance_m\na.png,b.png,0\n", "row 1: distance_m must"),
        ("left,right,distance_m\na.png,b.png,nan\n", "row 1: distance_m must"),
        ("left,right,distance_m\na.png,b.png,\n", "row 1: no distance_m"),
        ("left,right,distance_m\na.png,c.png,1\n", "row 1: no such right image c.png"),
        ("left,right,distance_m\n,b.png,1\n", "row 1: no left image"),
    ],
)
def test_bad_manifests(tmp_path: Path, text: str, match: str) -> None:
    with pytest.raises(CurveError, match=re.escape(match)):
        read_manifest(write_manifest(tmp_path, text))


def test_unreadable_manifest(tmp_path: Path) -> None:
    with pytest.raises(CurveError, match="cannot read manifest"):
        read_manifest(tmp_path / "nope.csv")
    (tmp_path / "bin.csv").write_bytes(b"\xff\xfe\x00left")
    with pytest.raises(CurveError, match="cannot read manifest"):
        read_manifest(tmp_path / "bin.csv")
