"""Each stage against plain OpenCV / numpy on the same frames."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from backend.live.calibration import LiveCalibration
from backend.live.cloud import point_cloud
from backend.live.colour import colourise, disparity_scale
from backend.live.enhance import (
    clahe,
    contrast_mask,
    contrast_mask_lightness,
    enhance,
    range_map,
    restore_attenuation,
)
from backend.live.frame import FrameProcessor
from backend.live.match import match, search_range
from backend.live.messages import message_of
from backend.live.rectify_stage import RectifyCache, scaled_model
from backend.live.settings import (
    CloudSettings,
    EnhanceSettings,
    LiveSettings,
    MatcherSettings,
    SettingsBox,
)
from backend.stereo.calib_file import stereo_model_from_dict
from backend.stereo.disparity import DisparitySearch
from hw.sim.camera import PinholeCamera
from tests.backend.live.helpers import pinhole_doc, shifted_pair
from tests.calib_store.store_docs import stereo_doc

W, H = 320, 240
FX, BASELINE = 400.0, 0.1
TRUE_D = 20  # px: Z = f B / d = 2 m


def ideal_calibration() -> LiveCalibration:
    model = stereo_model_from_dict(pinhole_doc(W, H, fx=FX, baseline_m=BASELINE))
    return LiveCalibration(model, (1,), "exact", 0, "v1")


def test_rectification_is_cv2_remap_with_cached_maps() -> None:
    model = stereo_model_from_dict(stereo_doc())  # 1292x964 with distortion and yaw 0
    left, right = shifted_pair(1292, 964, 30)
    cache = RectifyCache()
    scaled, rect = cache.get("v1", model, (1292, 964))
    assert scaled is model
    R1, _R2, P1, _P2, *_ = cv2.stereoRectify(
        model.left.K_array,
        model.left.dist_array,
        model.right.K_array,
        model.right.dist_array,
        (1292, 964),
        np.array(model.R_right_left),
        np.array(model.T_right_left),
        flags=cv2.CALIB_ZERO_DISPARITY,
        alpha=1.0,
    )
    mx, my = cv2.initUndistortRectifyMap(
        model.left.K_array, model.left.dist_array, R1, P1, (1292, 964), cv2.CV_32FC1
    )
    np.testing.assert_array_equal(rect.map_left[0], mx)
    processed = FrameProcessor()
    quick = MatcherSettings(num_disparities=16, min_disparity=0)  # the maps are the point here
    frame = processed.process(
        left,
        right,
        LiveCalibration(model, (1,), "exact", 0, "v1"),
        LiveSettings(matcher=quick, cloud=CloudSettings(enabled=False)),
    )
    expected = cv2.remap(left, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    np.testing.assert_array_equal(frame.left, expected)
    # cached per (calibration, image size): rebuilt only when either changes
    assert cache.get("v1", model, (1292, 964))[1] is rect and cache.builds == 1
    _half, half_rect = cache.get("v1", model, (646, 482))
    assert cache.builds == 2 and half_rect.map_left[0].shape == (482, 646)
    cache.get("v2", model, (646, 482))
    assert cache.builds == 3


def test_scaled_model_matches_the_simulators_scaling() -> None:
    model = stereo_model_from_dict(stereo_doc())
    camera = PinholeCamera(K=model.left.K_array, dist=model.left.dist_array, image_size=(1292, 964))
    quarter = camera.scaled(0.25)
    scaled = scaled_model(model, quarter.image_size)
    np.testing.assert_allclose(scaled.left.K_array, quarter.K, rtol=1e-12)
    assert scaled.image_size == quarter.image_size == (323, 241)
    assert scaled.T_right_left == model.T_right_left
    with pytest.raises(ValueError, match="another aspect ratio"):
        scaled_model(model, (640, 640))


def padded_sgbm(left: np.ndarray, right: np.ndarray, search: DisparitySearch) -> np.ndarray:
    """Plain OpenCV: pad both images on the left by min + num columns, StereoSGBM, crop."""
    block = 5
    channels = 1 if left.ndim == 2 else 3
    sgbm = cv2.StereoSGBM.create(
        minDisparity=search.min_disparity,
        numDisparities=search.num_disparities,
        blockSize=block,
        P1=8 * channels * block**2,
        P2=32 * channels * block**2,
        disp12MaxDiff=1,
        preFilterCap=63,
        uniquenessRatio=10,
        speckleWindowSize=100,
        speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_SGBM,
    )
    pad = search.min_disparity + search.num_disparities
    raw = sgbm.compute(
        cv2.copyMakeBorder(left, 0, 0, pad, 0, cv2.BORDER_REPLICATE),
        cv2.copyMakeBorder(right, 0, 0, pad, 0, cv2.BORDER_REPLICATE),
    )[:, pad:]
    return raw


def test_sgbm_stage_is_stereo_sgbm_on_the_remapped_pair() -> None:
    left, right = shifted_pair(W, H, TRUE_D)
    calibration = ideal_calibration()
    settings = LiveSettings(cloud=CloudSettings(enabled=False))
    frame = FrameProcessor().process(left, right, calibration, settings)
    assert frame.error is None and frame.rectified
    assert calibration.model is not None
    rect = RectifyCache().get("v1", calibration.model, (W, H))[1]
    left_r, right_r = (
        cv2.remap(i, *m, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        for i, m in ((left, rect.map_left), (right, rect.map_right))
    )
    np.testing.assert_array_equal(frame.left, left_r)
    search = frame.search
    assert search is not None
    # the range 0.5-10 m of f B = 40 px m: d in [4, 80]
    assert (search.min_disparity, search.num_disparities) == (4, 80)
    raw = padded_sgbm(left_r, right_r, search)
    assert frame.disparity is not None
    valid = raw >= search.min_disparity * 16
    columns = np.arange(W)[None, :]
    valid &= columns - raw / 16.0 >= -0.5
    np.testing.assert_array_equal(np.isfinite(frame.disparity), valid)
    np.testing.assert_array_equal(frame.disparity[valid], raw[valid] / 16.0)
    # and the plane is where it was put (away from the black border of the remap)
    centre = frame.disparity[40:-40, 60:-40]
    assert np.nanmedian(centre) == pytest.approx(TRUE_D, abs=0.1)
    assert np.mean(np.isfinite(centre)) > 0.9


def test_sgbm_without_the_pad_is_plain_stereo_sgbm() -> None:
    left, right = shifted_pair(W, H, TRUE_D)
    settings = MatcherSettings(full_width=False)
    search, _ = search_range(FX, BASELINE, W, settings)
    disparity = match(left, right, search, settings)
    block = 5
    raw = cv2.StereoSGBM.create(
        minDisparity=search.min_disparity,
        numDisparities=search.num_disparities,
        blockSize=block,
        P1=8 * 3 * block**2,
        P2=32 * 3 * block**2,
        disp12MaxDiff=1,
        preFilterCap=63,
        uniquenessRatio=10,
        speckleWindowSize=100,
        speckleRange=2,
    ).compute(left, right)
    valid = raw >= search.min_disparity * 16
    np.testing.assert_array_equal(np.isfinite(disparity), valid)
    np.testing.assert_array_equal(disparity[valid], raw[valid] / 16.0)
    assert not valid[:, : search.min_disparity + search.num_disparities - 1].any()


def test_bm_stage_is_stereo_bm() -> None:
    left, right = shifted_pair(W, H, TRUE_D, colour=False)
    settings = MatcherSettings(algorithm="bm", block_size=15, num_disparities=32, min_disparity=0)
    search, warnings = search_range(FX, BASELINE, W, settings)
    assert (search.min_disparity, search.num_disparities) == (0, 32) and warnings == ()
    disparity = match(left, right, search, settings)
    bm = cv2.StereoBM.create(numDisparities=32, blockSize=15)
    bm.setMinDisparity(0)
    bm.setUniquenessRatio(10)
    bm.setSpeckleWindowSize(100)
    bm.setSpeckleRange(2)
    bm.setDisp12MaxDiff(1)
    bm.setPreFilterCap(63)
    raw = bm.compute(left, right)
    valid = raw >= 0
    np.testing.assert_array_equal(np.isfinite(disparity), valid)
    np.testing.assert_array_equal(disparity[valid], raw[valid] / 16.0)
    assert np.nanmedian(disparity[:, 60:]) == pytest.approx(TRUE_D, abs=0.1)


def test_search_range_is_narrowed_to_fit_the_image() -> None:
    search, warnings = search_range(FX, BASELINE, 64, MatcherSettings(range_m=(0.2, 10.0)))
    assert search.min_disparity == 4 and search.num_disparities == 48
    assert "narrowed from 208 to 48 px" in warnings[0]
    with pytest.raises(ValueError, match="does not fit"):
        search_range(FX, BASELINE, 64, MatcherSettings(min_disparity=60))


def test_contrast_mask_formula() -> None:
    lightness = np.array([[10, 20, 30], [40, 50, 200]], dtype=np.uint8)  # median 35
    expected = np.clip(np.rint(1.5 * lightness.astype(float) - 0.5 * 35.0), 0, 255)
    np.testing.assert_array_equal(contrast_mask_lightness(lightness), expected.astype(np.uint8))
    np.testing.assert_array_equal(contrast_mask(lightness), expected.astype(np.uint8))
    # on a colour image it is the formula on CIELAB L, a and b untouched
    image = shifted_pair(16, 8, 1)[0]
    lab = cv2.cvtColor(image, cv2.COLOR_BGR2LAB)
    lab[:, :, 0] = contrast_mask_lightness(lab[:, :, 0])
    np.testing.assert_array_equal(contrast_mask(image), cv2.cvtColor(lab, cv2.COLOR_LAB2BGR))


def test_clahe_is_opencvs_on_lightness() -> None:
    image = shifted_pair(64, 48, 1)[0]
    lab = cv2.cvtColor(image, cv2.COLOR_BGR2LAB)
    lab[:, :, 0] = cv2.createCLAHE(clipLimit=3.0, tileGridSize=(4, 4)).apply(lab[:, :, 0])
    np.testing.assert_array_equal(
        clahe(image, clip=3.0, tiles=4), cv2.cvtColor(lab, cv2.COLOR_LAB2BGR)
    )
    # both, in the studies' order: contrast mask first
    both = enhance(
        image, EnhanceSettings(contrast_mask=True, clahe=True, clahe_clip=3.0, clahe_tiles=4)
    )
    np.testing.assert_array_equal(both, clahe(contrast_mask(image), clip=3.0, tiles=4))


def test_attenuation_restoration_undoes_exp_minus_c_r() -> None:
    rng = np.random.default_rng(1)
    true = rng.uniform(60, 120, (40, 50, 3))
    ranges = np.tile(np.linspace(0.5, 4.0, 50, dtype=np.float32), (40, 1))
    c = 0.2  # coastal water
    seen = np.rint(true * np.exp(-c * ranges)[:, :, None]).astype(np.uint8)
    restored = restore_attenuation(seen, ranges, c)
    assert np.max(np.abs(restored.astype(float) - true)) < 1.0 * np.exp(c * 4.0)
    # unknown ranges take the median of the known ones; nothing known: unchanged
    holes = ranges.copy()
    holes[:, :10] = np.nan
    patched = restore_attenuation(seen, holes, c)
    median = float(np.median(ranges[:, 10:]))
    expected = np.clip(
        np.rint(seen[:, :10].astype(np.float32) * np.exp(np.float32(c * median))), 0, 255
    )
    np.testing.assert_array_equal(patched[:, :10], expected.astype(np.uint8))
    np.testing.assert_array_equal(restore_attenuation(seen, np.full((40, 50), np.nan), c), seen)


def test_range_map_of_a_plane() -> None:
    disparity = np.full((5, 7), 20.0, dtype=np.float32)
    disparity[0, 0] = np.nan
    ranges = range_map(disparity, focal_px=400.0, baseline_m=0.1, cx=3.0, cy=2.0)
    assert ranges[2, 3] == pytest.approx(2.0)
    assert ranges[4, 6] == pytest.approx(2.0 * np.sqrt(1 + (3 / 400) ** 2 + (2 / 400) ** 2))
    assert np.isnan(ranges[0, 0])


def test_attenuation_in_the_pipeline_uses_the_stereo_range() -> None:
    left, right = shifted_pair(W, H, TRUE_D)
    no_cloud = CloudSettings(enabled=False)
    c = 0.33  # bay water
    plain = FrameProcessor().process(left, right, ideal_calibration(), LiveSettings(cloud=no_cloud))
    assert plain.disparity is not None
    ranges = range_map(
        plain.disparity, focal_px=FX, baseline_m=BASELINE, cx=(W - 1) / 2, cy=(H - 1) / 2
    )
    assert np.nanmedian(ranges[40:-40, 60:-40]) == pytest.approx(2.0 * 1.02, rel=0.03)
    expected = restore_attenuation(plain.left, ranges, c)
    # "current": matched first, then this frame's images restored with this frame's range
    current = LiveSettings(
        enhance=EnhanceSettings(attenuation_per_m=c, attenuation_range="current"), cloud=no_cloud
    )
    frame = FrameProcessor().process(left, right, ideal_calibration(), current)
    np.testing.assert_array_equal(frame.left, expected)
    np.testing.assert_array_equal(frame.disparity, plain.disparity)
    # "previous": the first frame has no range yet, the second uses the first one's
    previous = LiveSettings(enhance=EnhanceSettings(attenuation_per_m=c), cloud=no_cloud)
    processor = FrameProcessor()
    first = processor.process(left, right, ideal_calibration(), previous)
    np.testing.assert_array_equal(first.left, plain.left)
    second = processor.process(left, right, ideal_calibration(), previous)
    np.testing.assert_array_equal(second.left, expected)


def test_colourised_disparity_and_its_scale() -> None:
    search = DisparitySearch(min_disparity=4, num_disparities=80)
    scale = disparity_scale(search, focal_px=FX, baseline_m=BASELINE)
    assert scale.min_px == 4 and scale.max_px == 83
    assert scale.ticks[0] == (4.0, pytest.approx(10.0), 0.0)
    assert scale.ticks[-1] == (83.0, pytest.approx(40.0 / 83.0), 1.0)
    disparity = np.array([[4.0, 83.0, np.nan, 43.5]], dtype=np.float32)
    bgr = colourise(disparity, scale)
    assert bgr.shape == (1, 4, 3) and bgr.dtype == np.uint8
    lut = cv2.applyColorMap(np.array([[0, 255, 128]], dtype=np.uint8), cv2.COLORMAP_TURBO)
    np.testing.assert_array_equal(bgr[0, [0, 1, 3]], lut[0])
    np.testing.assert_array_equal(bgr[0, 2], [0, 0, 0])
    assert cv2.imencode(".jpg", bgr)[0]


def test_point_cloud_of_a_plane() -> None:
    left, right = shifted_pair(W, H, TRUE_D)
    settings = LiveSettings(cloud=CloudSettings(step=2, voxel_m=0.02, max_points=500))
    frame = FrameProcessor().process(left, right, ideal_calibration(), settings)
    cloud = frame.cloud
    assert cloud is not None and cloud.triangulated > 5000
    assert len(cloud.points_m) == 500 and cloud.points_m.dtype == np.float32
    assert np.median(cloud.points_m[:, 2]) == pytest.approx(2.0, rel=0.01)
    assert cloud.colours.shape == (500, 3) and cloud.colours.dtype == np.uint8
    # no cap, no voxels: every triangulated point keeps the colour of its left pixel (RGB)
    model = ideal_calibration().model
    assert model is not None and frame.disparity is not None
    raw = point_cloud(
        model, frame.disparity, frame.left, CloudSettings(step=4, voxel_m=0.0, outlier_neighbours=0)
    )
    assert len(raw.points_m) == raw.triangulated
    z = raw.points_m[:, 2]
    x_px = np.rint(raw.points_m[:, 0] / z * FX + (W - 1) / 2).astype(int)
    y_px = np.rint(raw.points_m[:, 1] / z * FX + (H - 1) / 2).astype(int)
    np.testing.assert_array_equal(raw.colours, frame.left[y_px, x_px][:, ::-1])


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"num_disparities": 40}, "multiple of 16"),
        ({"num_disparities": 0}, "multiple of 16"),
        ({"block_size": 4}, "odd"),
        ({"algorithm": "bm", "block_size": 3}, "within 5..255"),
        ({"algorithm": "gc"}, "algorithm"),
        ({"range_m": (2.0, 1.0)}, "0 < min < max"),
        ({"uniqueness_ratio": 101}, "uniqueness_ratio"),
        ({"mode": "fast"}, "mode"),
        ({"pre_filter_cap": 0}, "pre_filter_cap"),
    ],
)
def test_bad_matcher_settings_are_refused(changes: dict[str, object], message: str) -> None:
    box = SettingsBox()
    before = box.get()
    with pytest.raises(ValueError, match=message):
        box.update(matcher=changes)
    assert box.get() is before


def test_settings_box_updates() -> None:
    box = SettingsBox()
    new = box.update(
        matcher={"algorithm": "bm", "block_size": 15, "range_m": [1, 5]}, allow_extrapolation=True
    )
    assert new.matcher.algorithm == "bm" and new.matcher.range_m == (1.0, 5.0)
    assert new.allow_extrapolation and box.get() is new
    assert new.as_dict()["matcher"]["block_size"] == 15
    with pytest.raises(ValueError, match="unknown live setting"):
        box.update(speed=3)
    with pytest.raises(ValueError, match="unknown enhance setting"):
        box.update(enhance={"sharpen": True})
    with pytest.raises(ValueError, match="attenuation_per_m"):
        box.update(enhance={"attenuation_per_m": -1})


def test_a_stage_error_leaves_the_raw_images() -> None:
    left, right = shifted_pair(W, W, TRUE_D)  # square frames, a 4:3 calibration
    frame = FrameProcessor().process(left, right, ideal_calibration(), LiveSettings())
    assert frame.error is not None and "another aspect ratio" in frame.error
    assert frame.left is left and not frame.rectified and frame.disparity is None


def test_a_stage_error_is_its_message_without_the_python_class() -> None:
    """The new user's Live view said "ValueError: the right camera must sit ...": the message
    alone is what a user reads (a calibration whose right camera is to the left)."""
    doc = pinhole_doc(W, H, fx=FX, baseline_m=BASELINE)
    doc["T"] = [BASELINE, 0.0, 0.0]  # the right camera to the left of the left one
    calibration = LiveCalibration(stereo_model_from_dict(doc), (1,), "exact", 0, "v1")
    left, right = shifted_pair(W, H, TRUE_D)
    frame = FrameProcessor().process(left, right, calibration, LiveSettings())
    assert frame.error is not None
    assert frame.error.startswith("the right camera must sit to the right of the left one")
    assert frame.warnings == [frame.error] and "Error" not in frame.error


def test_message_of_is_the_first_line_or_the_class() -> None:
    assert message_of(ValueError("bad T\nmore")) == "bad T"
    assert message_of(cv2.error("OpenCV(4.9) (-215) assert")) == "OpenCV(4.9) (-215) assert"
    assert message_of(KeyError()) == "KeyError"
