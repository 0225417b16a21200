"""Diff of two stereo documents: angles, millimetres, metrics and the range change they imply."""

from __future__ import annotations

import math

import numpy as np
import pytest

from calib_store.db import StoreError
from calib_store.diff import Change, diff_versions, is_significant, ypr_deg
from tests.calib_store.store_docs import rotation, stereo_doc


def _by_name(changes: tuple[Change, ...]) -> dict[str, Change]:
    return {c.name: c for c in changes}


@pytest.mark.parametrize("angles", [(0.1, -0.05, 0.02), (-0.3, 0.2, -0.1), (0.0, 0.0, 0.0)])
def test_yaw_pitch_roll_follow_the_architecture_convention(angles: tuple[float, ...]) -> None:
    yaw, pitch, roll = angles
    got = ypr_deg(rotation(yaw=yaw, pitch=pitch, roll=roll))
    assert got == pytest.approx([math.degrees(a) for a in angles], abs=1e-9)


def test_identical_versions_differ_by_nothing() -> None:
    result = diff_versions(stereo_doc(), stereo_doc(), {"rms_px": 0.2}, {"rms_px": 0.2})
    assert all(c.delta == 0.0 for c in result.parameters if c.name != "R.relative_angle_deg")
    assert result.metrics == ()
    assert [r.change_m for r in result.range_changes] == pytest.approx([0, 0, 0], abs=1e-12)
    assert [r.distance_m for r in result.range_changes] == [1.0, 2.0, 3.0]


def test_parameters_in_pixels_degrees_and_millimetres() -> None:
    a = stereo_doc()
    b = stereo_doc(fx=1630.0, baseline_m=0.2915, yaw=math.radians(0.5), k1=-0.1)
    changes = _by_name(diff_versions(a, b).parameters)
    assert changes["left.fx"].delta == pytest.approx(5.0)
    assert changes["right.fy"].delta == pytest.approx(5.0)
    assert changes["left.cx"].delta == 0.0
    assert changes["left.dist.k1"].delta == pytest.approx(0.02)
    assert changes["right.dist.k3"].delta == 0.0
    assert changes["R.yaw_deg"].delta == pytest.approx(0.5)
    assert changes["R.pitch_deg"].delta == pytest.approx(0.0, abs=1e-12)
    assert changes["R.relative_angle_deg"].delta == pytest.approx(0.5)
    assert changes["T.x_mm"].delta == pytest.approx(-1.5)
    assert changes["baseline_mm"].a == pytest.approx(290.0)
    assert changes["baseline_mm"].delta == pytest.approx(1.5)
    assert changes["baseline_mm"].unit == "mm"


def test_a_longer_baseline_reads_every_range_longer_by_its_ratio() -> None:
    result = diff_versions(stereo_doc(baseline_m=0.29), stereo_doc(baseline_m=0.29 * 1.01))
    assert [r.percent for r in result.range_changes] == pytest.approx([1.0, 1.0, 1.0])


def test_a_yaw_difference_gives_about_minus_z_squared_over_b() -> None:
    dyaw = math.radians(0.05)
    result = diff_versions(stereo_doc(), stereo_doc(yaw=dyaw))
    for r in result.range_changes:
        z = r.distance_m
        exact = 1.0 / (1.0 / z + dyaw / 0.29) - z  # Z_B = B / (B / Z + dyaw)
        assert r.change_m == pytest.approx(exact, rel=1e-9)
        assert r.change_m == pytest.approx(-(z**2) / 0.29 * dyaw, rel=0.02)
    assert result.range_changes[2].change_m < result.range_changes[0].change_m < 0


def test_metrics_metric_by_metric() -> None:
    result = diff_versions(
        stereo_doc(),
        stereo_doc(),
        {"rms_px": 0.2, "per_view_rms_px": {"01": 0.1}, "note": "x"},
        {"rms_px": 0.25, "per_view_rms_px": {"01": 0.1, "02": 0.3}},
    )
    metrics = _by_name(result.metrics)
    assert set(metrics) == {"rms_px", "per_view_rms_px.02"}
    assert metrics["rms_px"].delta == pytest.approx(0.05)
    assert (metrics["per_view_rms_px.02"].a, metrics["per_view_rms_px.02"].b) == (None, 0.3)


def test_curves_compare_a_b_and_the_exact_range_change() -> None:
    a = {"kind": "distance_curve", "a": 13170.0, "b": -1.035, "points": [1, 2], "medium": "water"}
    b = {"kind": "distance_curve", "a": 13000.0, "b": -1.0, "points": [3], "medium": "air"}
    result = diff_versions(a, b)
    assert [c.name for c in result.parameters] == ["a", "b"]
    assert [c.delta for c in result.parameters] == pytest.approx([-170.0, 0.035])
    for change in result.range_changes:  # B at the disparity A maps to Z
        d = (change.distance_m / 13170.0) ** (1 / -1.035)
        assert change.z_b_m == pytest.approx(13000.0 / d)
    assert result.warnings == ("A is water, B is air: the range change compares different media",)
    with pytest.raises(StoreError, match="needs a > 0"):
        diff_versions(a, {**b, "a": -1.0})


def test_verged_models_compare_coefficients_and_other_kinds_every_leaf() -> None:
    coefficients = {"yaw": [0.1, 0.002, 0.0], "Tx": [-0.29, 0.0, 0.0]}
    a = {"kind": "verged_model", "coefficients": coefficients, "fit_residuals": [1.0]}
    b = {**a, "coefficients": {**coefficients, "yaw": [0.1, 0.003, 0.0]}, "fit_residuals": [2.0]}
    result = diff_versions(a, b)
    assert [c.name for c in result.parameters] == ["coefficients.yaw.1"]
    assert [c.delta for c in result.parameters] == pytest.approx([0.001])
    assert result.range_changes == ()
    other = diff_versions({"kind": "intrinsics", "fx": 1.0}, {"kind": "intrinsics", "fx": 2.0})
    assert [(c.name, c.delta) for c in other.parameters] == [("fx", 1.0)]
    assert np.isfinite(other.to_dict()["parameters"][0]["delta"])


def test_different_kinds_are_not_compared() -> None:
    with pytest.raises(StoreError, match="cannot compare a stereo document with a verged_model"):
        diff_versions(stereo_doc(), {"kind": "verged_model"})


def test_the_relative_angle_of_identical_rotations_is_zero_to_rounding() -> None:
    R = rotation(yaw=0.2, pitch=-0.1, roll=0.05).tolist()
    a, b = stereo_doc(), stereo_doc()
    a["R"], b["R"] = R, R
    changes = _by_name(diff_versions(a, b).parameters)
    assert abs(changes["R.relative_angle_deg"].delta or 0.0) < 1e-12  # arccos gave ~1e-6
    tiny = stereo_doc(yaw=1e-7)
    angle = _by_name(diff_versions(stereo_doc(), tiny).parameters)["R.relative_angle_deg"]
    assert angle.delta == pytest.approx(math.degrees(1e-7), rel=1e-6)


def test_metric_units_follow_the_names_and_tiny_deltas_are_not_significant() -> None:
    metrics_a = {"rms_px": 0.2, "err_percent": 1.0, "z_m": 1.0, "t_mm": 2.0, "a_deg": 1.0, "n": 3}
    metrics_b = {k: v * 2 for k, v in metrics_a.items()}
    units = {
        c.name: c.unit
        for c in diff_versions(stereo_doc(), stereo_doc(), metrics_a, metrics_b).metrics
    }
    assert units == {
        "rms_px": "px",
        "err_percent": "%",
        "z_m": "m",
        "t_mm": "mm",
        "a_deg": "deg",
        "n": "",
    }
    assert not is_significant(Change("x", 1000.0, 1000.0 + 1e-7, 1e-7, ""))
    assert not is_significant(Change("x", 0.0, 1e-12, 1e-12, ""))
    assert is_significant(Change("x", 1.0, 1.001, 0.001, ""))
    assert is_significant(Change("x", 1.0, None, None, ""))


def test_a_warning_for_other_rigs_and_other_verge_positions() -> None:
    result = diff_versions(stereo_doc(), stereo_doc(), rigs=("tank", "boat"), verge_steps=(-2, 0))
    assert result.warnings == (
        "A is of rig 'tank', B of rig 'boat'",
        "A holds at verge position -2, B at 0: the difference includes the verge",
    )
    assert (
        diff_versions(stereo_doc(), stereo_doc(), rigs=("t", "t"), verge_steps=(None, 0)).warnings
        == ()
    )
