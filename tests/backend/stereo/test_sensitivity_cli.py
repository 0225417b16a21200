"""``vergecal sensitivity``: the installed console script, its outputs and every bad input."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from tests.backend.cli_helpers import assert_one_line_error, run_vergecal

"""The installed console script beside this interpreter (the project's virtual environment)."""

CAMERA = {"K": [[1625.0, 0, 646], [0, 1625.0, 482], [0, 0, 1]], "dist": [0] * 5, "rms_px": 0.1}
CALIBRATION = {
    "kind": "stereo",
    "model": "pinhole",
    "medium": "water",
    "image_size": [1292, 964],
    "left": CAMERA,
    "right": CAMERA,
    "R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
    "T": [-0.29, 0, 0],
}
TABLE = (
    "verge_steps,distance_m,range_error_percent\n"
    "0,1,1.0\n0,2,3.0\n0,3,6.0\n-2,1,-0.5\n-2,2,0.8\n-2,3,2.4\n2,2.5,0.1\n"
)


def run(*argv: str | Path) -> subprocess.CompletedProcess[str]:
    return run_vergecal("sensitivity", *argv)


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("sensitivity_cli")
    contents = {
        "calib.json": json.dumps(CALIBRATION),
        "errors.csv": TABLE,
        "not_json.json": "{",
        "verged.json": json.dumps({"kind": "verged_model"}),
        "no_column.csv": "verge_steps,distance_m\n0,1\n",
        "bad_row.csv": "verge_steps,distance_m,range_error_percent\n0,1,x\n",
    }
    paths = {}
    for name, text in contents.items():
        paths[name] = folder / name
        paths[name].write_text(text, encoding="utf-8")
    paths["missing"] = folder / "missing.json"
    return paths


def test_json(files: dict[str, Path]) -> None:
    done = run("--calib", files["calib.json"], "--distances", "1,2.5", "--json")
    assert done.returncode == 0, done.stderr
    (line,) = done.stdout.strip().splitlines()
    out = json.loads(line)
    assert out["baseline_m"] == pytest.approx(0.29) and out["focal_px"] == pytest.approx(1625.0)
    assert out["medium"] == "water" and "recommendation" not in out
    assert [r["distance_m"] for r in out["rows"]] == [1.0, 2.5]
    assert out["rows"][1]["dz_db_per_cm_m"] == pytest.approx(0.01 * 2.5 / 0.29)
    assert out["rows"][1]["dz_dyaw_per_deg_m"] == pytest.approx(-0.0174533 * 2.5**2 / 0.29)
    assert out["rows"][1]["from_1px_disparity_m"] == pytest.approx(-(2.5**2) / (1625 * 0.29))


def test_json_with_a_recommendation(files: dict[str, Path]) -> None:
    done = run(
        "--calib", files["calib.json"], "--errors", files["errors.csv"], "--target-distance", "1.5",
        "--json",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert len(out["rows"]) == 5  # the default distances
    rec = out["recommendation"]
    assert rec["verge_steps"] == -2 and rec["expected_error_percent"] == pytest.approx(0.15)
    assert rec["runner_up"]["verge_steps"] == 0
    assert [r["line"] for r in rec["best"]["rows"]] == [5, 6]
    assert rec["refused"] == [
        {"verge_steps": 2, "reason": "measured only at 2.5 m; not extrapolated"}
    ]


def test_text(files: dict[str, Path]) -> None:
    done = run(
        "--calib", files["calib.json"], "--errors", files["errors.csv"], "--target-distance", "2.5"
    )
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0].startswith("rectified f 1625.0 px, B 0.2900 m (water)")
    assert len(lines) == 2 + 5 + 1
    assert lines[4].split()[0] == "2.00"
    assert lines[7].startswith("recommended verge position at 2.5 m: 2 steps, expected range")
    assert "runner-up -2 steps (+1.60 %)" in lines[7]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--calib", "{missing}"], "does not exist"),
        (["--calib", "{not_json.json}"], "is not valid JSON"),
        (["--calib", "{verged.json}"], "field 'kind'"),
        (["--calib", "{calib.json}", "--distances", "1,x"], "--distances must be comma-separated"),
        (["--calib", "{calib.json}", "--distances", "1,0"], "--distances must all be positive"),
        (["--calib", "{calib.json}", "--errors", "{errors.csv}"], "go together"),
        (["--calib", "{calib.json}", "--target-distance", "2"], "go together"),
        (
            ["--calib", "{calib.json}", "--errors", "{errors.csv}", "--target-distance", "-1"],
            "--target-distance must be a positive",
        ),
        (
            ["--calib", "{calib.json}", "--errors", "{missing}", "--target-distance", "2"],
            "does not exist",
        ),
        (
            ["--calib", "{calib.json}", "--errors", "{no_column.csv}", "--target-distance", "2"],
            "missing column(s) range_error_percent",
        ),
        (
            ["--calib", "{calib.json}", "--errors", "{bad_row.csv}", "--target-distance", "2"],
            "line 2: range_error_percent 'x' is not a number",
        ),
        (
            ["--calib", "{calib.json}", "--errors", "{errors.csv}", "--target-distance", "4"],
            "refusing to extrapolate",
        ),
        (["--distances", "1"], "required: --calib"),
    ],
)
def test_bad_input(files: dict[str, Path], argv: list[str], message: str) -> None:
    named = {f"{{{name}}}": str(path) for name, path in files.items()}
    done = run(*(named.get(a, a) for a in argv))
    assert_one_line_error(done, message)
