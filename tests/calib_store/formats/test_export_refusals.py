"""What a format cannot hold is refused on export, with the reason; nothing is written."""

from __future__ import annotations

from pathlib import Path

import pytest

from calib_store.formats import FormatError, export_calibration

TARGETS = {"opencv": "c.yml", "ros": "ros", "kalibr": "k.yaml"}


@pytest.mark.parametrize("fmt", TARGETS)
def test_a_refractive_model_is_only_json(fmt, refractive_calibration, tmp_path: Path) -> None:
    path = tmp_path / TARGETS[fmt]
    with pytest.raises(FormatError, match=r"refractive calibration .* export it as json") as info:
        export_calibration(refractive_calibration, fmt, path)
    assert str(path) in str(info.value) and "depends on the distance" in str(info.value)
    assert not path.exists()


def test_kalibr_refuses_k3(real_calibration, tmp_path: Path) -> None:
    path = tmp_path / "k.yaml"
    with pytest.raises(
        FormatError, match=r"kalibr's radtan model has no k3; this calibration has k3 = "
    ) as info:
        export_calibration(real_calibration, "kalibr", path)
    assert "(field 'left.dist', coefficient 5; the format holds k1, k2, p1, p2)" in str(info.value)
    assert str(info.value).endswith(
        "export as opencv or json, which hold it (dropping it would change the camera model)"
    )
    assert not path.exists()


def test_kalibr_refuses_skew(no_k3_calibration, tmp_path: Path) -> None:
    no_k3_calibration["right"]["K"][0][1] = 0.5
    with pytest.raises(FormatError, match=r"'right.K' has a skew"):
        export_calibration(no_k3_calibration, "kalibr", tmp_path / "k.yaml")


def test_ros_refuses_thin_prism(real_calibration, tmp_path: Path) -> None:
    real_calibration["left"]["dist"] += [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.001]
    with pytest.raises(
        FormatError, match=r"rational_polynomial model has no s4; this calibration has s4 = 0.001"
    ):
        export_calibration(real_calibration, "ros", tmp_path / "ros")
    assert not (tmp_path / "ros").exists()


def test_ros_needs_a_folder(real_calibration, tmp_path: Path) -> None:
    (tmp_path / "file").write_text("x")
    with pytest.raises(FormatError, match="writes a folder"):
        export_calibration(real_calibration, "ros", tmp_path / "file")


def test_an_invalid_document_is_not_exported(real_calibration, tmp_path: Path) -> None:
    real_calibration["R"][0][0] = 2.0
    for fmt in ("json", "opencv"):
        with pytest.raises(FormatError, match="document is invalid: field 'R' must be a rotation"):
            export_calibration(real_calibration, fmt, tmp_path / "out")
    assert not (tmp_path / "out").exists()
    with pytest.raises(FormatError, match="unknown format"):
        export_calibration(real_calibration, "matlab", tmp_path / "out")
