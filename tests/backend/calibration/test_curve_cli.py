"""The real console script: ``vergecal calibrate curve`` on drawn targets, and every bad input."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import cv2
import pytest

from tests.backend.calibration.test_curve import scene_pair
from tests.backend.cli_helpers import assert_one_line_error, run_vergecal

A, B = 60.0, -1.0  # the drawn rig: d = (z / A) ** (1 / B) pixels
DISTANCES = (0.8, 1.1, 1.5, 2.0, 2.6, 3.5)


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return run_vergecal("calibrate", "curve", *args)


def _write_pair(folder: Path, name: str, x_left: float, x_right: float, y: float = 75.0) -> None:
    for side, x in (("left", x_left), ("right", x_right)):
        image, _ = scene_pair((x, y), 8.0, seed=0 if side == "left" else 1)
        cv2.imwrite(str(folder / side / f"{name}.png"), image)


@pytest.fixture(scope="module")
def drawn(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A manifest folder: 6 pairs at DISTANCES, one cut off by the right image's border, and the
    backgrounds (``bg/left.png``, ``bg/right.png``)."""
    folder = tmp_path_factory.mktemp("curve")
    for sub in ("left", "right", "bg"):
        (folder / sub).mkdir()
    for side, seed in (("left", 0), ("right", 1)):
        _, empty = scene_pair((0.0, 0.0), 0.0, seed=seed)
        cv2.imwrite(str(folder / "bg" / f"{side}.png"), empty)
    lines = ["left,right,distance_m"]
    for k, z in enumerate(DISTANCES):
        d = (z / A) ** (1 / B)
        _write_pair(folder, f"{k:02d}", 100.0 + d / 2, 100.0 - d / 2)
        lines.append(f"left/{k:02d}.png,right/{k:02d}.png,{z}")
    _write_pair(folder, "edge", 60.0, 4.0)  # 1 m would be d = 60; the right one is cut off
    lines.append("left/edge.png,right/edge.png,1.0")
    (folder / "points.csv").write_text("\n".join(lines) + "\n")
    return folder


def _args(folder: Path, manifest: str = "points.csv") -> list[str]:
    return [
        "--manifest",
        str(folder / manifest),
        "--background-left",
        str(folder / "bg" / "left.png"),
        "--background-right",
        str(folder / "bg" / "right.png"),
    ]


def test_fit_json_out_and_warning(drawn: Path, tmp_path: Path) -> None:
    out = tmp_path / "curve.json"
    result = _run(*_args(drawn), "--json", "--out", str(out))
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)  # the warning is not in it
    assert data["kind"] == "distance_curve" and json.loads(out.read_text()) == data
    assert data["a"] == pytest.approx(A, rel=0.01) and data["b"] == pytest.approx(B, abs=0.01)
    assert data["rmse_percent"] < 0.3 and data["points_used"] == 6
    edge = data["points"][6]
    assert edge["outside"] and not edge["used"] and edge["label"] == "row 7 (left/edge.png)"
    assert edge["outside_reasons"] == ["cut off by the right image border"]
    assert data["provenance"]["argv"][:3] == ["vergecal", "calibrate", "curve"]
    assert set(data["provenance"]["image_sha256"]) == {p["label"] for p in data["points"]}
    assert data["provenance"]["spot_settings"]["threshold_sigma"] == 6.0
    warning = result.stderr.strip().splitlines()
    assert len(warning) == 1 and warning[0].startswith("vergecal: warning: row 7 (left/edge.png)")
    assert "outside the common field of view" in warning[0] and "left out of the fit" in warning[0]


def test_text_report_and_include_outside(drawn: Path) -> None:
    result = _run(*_args(drawn))
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0].startswith("z = a * d^b: a = ") and "b = -0.99" in lines[0]
    assert lines[1] == "valid in water only"
    assert lines[2].startswith("fit on 6 points: RMSE ")
    assert "1 outside the common field of view left out" in lines[2]
    assert lines[-1].startswith("row 7 (left/edge.png)") and lines[-1].endswith("outside")
    both = _run(*_args(drawn), "--include-outside", "--json")
    assert both.returncode == 0, both.stderr
    data = json.loads(both.stdout)
    assert data["points_used"] == 7 and data["include_outside"]
    assert (data["medium"], data["verge_steps"]) == ("water", None)
    air = _run(*_args(drawn), "--medium", "air", "--verge-steps", "-2")
    assert air.stdout.splitlines()[1] == "valid in air at verge position -2 only"
    recorded = json.loads(_run(*_args(drawn), "--verge-steps", "3", "--json").stdout)
    assert recorded["verge_steps"] == 3
    assert "fitted anyway (--include-outside)" in both.stderr
    assert data["rmse_percent"] > json.loads(_run(*_args(drawn), "--json").stdout)["rmse_percent"]


def _manifest(
    folder: Path, name: str, rows: list[str], header: str = "left,right,distance_m"
) -> str:
    (folder / name).write_text("\n".join([header, *rows]) + "\n")
    return name


@pytest.mark.parametrize(
    ("rows", "match"),
    [
        (["left/00.png,right/00.png,1", "left/01.png,right/01.png,2"], "at least 3 usable points"),
        (["left/00.png,right/00.png,1"] * 3, "distinct distances, got 3 at 1"),
        (
            [
                "left/00.png,right/00.png,1",
                "left/01.png,right/01.png,2",
                "left/edge.png,right/edge.png,1",
            ],
            "1 outside the common field of view left out (--include-outside fits those too)",
        ),
        (["left/00.png,right/00.png,one"], "row 1: distance_m must be a positive number"),
        (["left/00.png,right/00.png,1", "left/01.png,right/01.png,-2"], "row 2: distance_m must"),
        (["left/00.png,right/99.png,1"], "row 1: no such right image right/99.png"),
        (["left/00.png,bg/right.png,1"], "row 1 (left/00.png): right image: no target found"),
        (["left/00.png,right/junk.png,1"], "row 1 (left/00.png): right image: cannot decode"),
        (
            ["left/small.png,right/00.png,1"],
            "left image: the image is 100x75 px but its background",
        ),
    ],
)
def test_bad_input_one_line_nothing_written(
    drawn: Path, tmp_path: Path, rows: list[str], match: str
) -> None:
    (drawn / "right" / "junk.png").write_bytes(b"not a png")
    small, _ = scene_pair((50.0, 37.0), 8.0, size=(100, 75))
    cv2.imwrite(str(drawn / "left" / "small.png"), small)
    out = tmp_path / "curve.json"
    result = _run(*_args(drawn, _manifest(drawn, "bad.csv", rows)), "--out", str(out))
    assert_one_line_error(result, match)
    assert not out.exists()


def test_bad_files(drawn: Path, tmp_path: Path) -> None:
    out = tmp_path / "curve.json"
    assert_one_line_error(
        _run(*_args(drawn, _manifest(drawn, "cols.csv", ["a,b"], header="left,right"))),
        "the header must have the columns left,right,distance_m (missing distance_m)",
    )
    assert_one_line_error(_run(*_args(drawn, "missing.csv")), "cannot read manifest")
    args = _args(drawn)
    args[3] = str(drawn / "bg" / "nope.png")
    assert_one_line_error(_run(*args, "--out", str(out)), "--background-left: cannot read image")
    args = _args(drawn)
    args[5] = str(drawn / "right" / "junk.png")
    (drawn / "right" / "junk.png").write_bytes(b"not a png")
    assert_one_line_error(_run(*args), "--background-right: cannot decode image")
    assert_one_line_error(
        _run(*_args(drawn), "--out", str(tmp_path / "no" / "c.json")), "--out: no such"
    )
    missing = _run("--manifest", "x.csv")
    assert missing.returncode == 2 and "--background-left" in missing.stderr
    assert not out.exists()
