"""The real console script: ``vergecal calibrate stereo`` on real data and on bad input."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

VERGECAL = Path(sys.executable).with_name("vergecal")
CONTRACT = {
    "image_size",
    "left",
    "right",
    "R",
    "T",
    "baseline_m",
    "rms_px",
    "epipolar_rms_px",
    "views_used",
    "views_rejected",
    "per_view_rms_px",
}


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(VERGECAL), "calibrate", "stereo", *args],
        capture_output=True,
        text=True,
        check=False,
    )


def _copy(source: Path, folder: Path, names: list[str] | None = None) -> Path:
    folder.mkdir()
    for path in sorted(source.glob("*.jpg")):
        if names is None or path.stem[-2:] in names:
            shutil.copy(path, folder / path.name)
    return folder


def test_json_on_the_opencv_pairs(opencv_pairs: Path, tmp_path: Path) -> None:
    out, cache = tmp_path / "calib.json", tmp_path / "cache"
    args = [str(opencv_pairs), "--board", "9x6", "--square", "1.0", "--json"]
    result = _run(*args, "--out", str(out), "--cache", str(cache))
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert CONTRACT <= data.keys()
    assert data["image_size"] == [640, 480] and data["views_used"] == 13
    assert data["rms_px"] <= 0.217 and abs(data["baseline_m"] - 3.328) < 0.005 * 3.328
    assert len(data["left"]["K"]) == 3 and len(data["right"]["dist"]) == 5
    assert data["views_rejected"] == [] and len(data["per_view_rms_px"]) == 13
    assert data["kind"] == "stereo" and data["medium"] == "air"
    assert data["provenance"]["argv"][:3] == ["vergecal", "calibrate", "stereo"]
    assert len(data["provenance"]["image_sha256"]) == 13
    assert json.loads(out.read_text())["R"] == data["R"]
    again = _run(*args, "--cache", str(cache))  # from the corner cache
    assert again.returncode == 0 and json.loads(again.stdout)["T"] == data["T"]
    assert data["provenance"]["solve"]["fixed_intrinsics"] == [] and data["left"]["dist"][4] != 0
    held = _run(*args, "--cache", str(cache), "--fix-k3")
    assert held.returncode == 0, held.stderr
    held_data = json.loads(held.stdout)
    assert held_data["left"]["dist"][4] == 0 and held_data["right"]["dist"][4] == 0
    assert held_data["provenance"]["solve"]["fixed_intrinsics"] == ["k3"]


def test_air_reference_fills_the_water_air_ratio(opencv_pairs: Path, tmp_path: Path) -> None:
    board = [str(opencv_pairs), "--board", "9x6", "--square", "1.0"]
    air = tmp_path / "air.json"
    assert _run(*board, "--out", str(air)).returncode == 0
    result = _run(*board, "--medium", "water", "--air", str(air), "--json")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert data["medium"] == "water" and data["water_air_focal_ratio"] == 1.0  # same images


def _bad(tmp_path: Path, opencv_pairs: Path, case: str) -> list[str]:
    board = ["--board", "9x6", "--square", "1.0"]
    if case == "missing folder":
        return [str(tmp_path / "nowhere"), *board]
    if case == "corrupt image":
        folder = _copy(opencv_pairs, tmp_path / "pairs")
        (folder / "right04.jpg").write_bytes(b"\xff\xd8 truncated")
        return [str(folder), *board]
    if case == "mismatched names":
        folder = _copy(opencv_pairs, tmp_path / "pairs")
        (folder / "right04.jpg").rename(folder / "right15.jpg")
        return [str(folder), *board]
    if case == "board never found":
        return [str(opencv_pairs), "--board", "7x7", "--square", "1.0"]
    if case == "too few views":
        return [str(_copy(opencv_pairs, tmp_path / "pairs", ["01", "02"])), *board]
    if case == "empty folder":
        (tmp_path / "empty").mkdir()
        return [str(tmp_path / "empty"), *board]
    if case == "air file of another kind":
        (tmp_path / "air.json").write_text('{"kind": "verged"}')
        return [str(opencv_pairs), *board, "--medium", "water", "--air", str(tmp_path / "air.json")]
    if case == "bad board":
        return [str(opencv_pairs), "--board", "nine", "--square", "1.0"]
    raise AssertionError(case)


@pytest.mark.parametrize(
    "case",
    [
        "missing folder",
        "corrupt image",
        "mismatched names",
        "board never found",
        "too few views",
        "empty folder",
        "air file of another kind",
        "bad board",
    ],
)
def test_bad_input_is_one_line_and_writes_nothing(
    case: str, opencv_pairs: Path, tmp_path: Path
) -> None:
    out = tmp_path / "calib.json"
    result = _run(*_bad(tmp_path, opencv_pairs, case), "--out", str(out))
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vergecal"), result.stderr
    assert "Traceback" not in result.stderr and result.stdout == ""
    assert not out.exists() and not list(tmp_path.glob(".calib.json*"))


def test_the_summary_warns_what_a_small_rms_hides(opencv_pairs: Path, tmp_path: Path) -> None:
    board = ["--board", "9x6", "--square", "0.025"]
    clean = _run(str(opencv_pairs), *board)
    assert clean.returncode == 0, clean.stderr
    assert "warning:" not in clean.stdout and "held at 0" not in clean.stdout
    same = tmp_path / "same"  # one board pose, five times: RMS 0.16 px, the geometry meaningless
    same.mkdir()
    for k in range(1, 6):
        for side in ("left", "right"):
            shutil.copy(opencv_pairs / f"{side}01.jpg", same / f"{side}{k:02d}.jpg")
    result = _run(str(same), *board, "--fix-k3")
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert "held at 0 (not fitted): k3" in lines
    assert (
        "warning: only 1 distinct board pose(s) in 5 views (>= 3 needed): repeated poses do not "
        "pin down the calibration"
    ) in lines
