"""``vergecal sim capture`` through the real console script: bad input is one line, exit 2."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

VERGECAL = str(Path(sys.executable).with_name("vergecal"))


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [VERGECAL, "sim", "capture", *args], capture_output=True, text=True, check=False
    )


@pytest.mark.parametrize(
    ("make", "extra", "message"),
    [
        (None, ["--rig", "{dir}/missing.json"], "cannot read rig description"),
        ('{"baseline_m": 0.29,', ["--rig", "{rig}"], "is not valid JSON"),
        ('{"baseline_m": -1}', ["--rig", "{rig}"], "'baseline_m' must be > 0"),
        ('{"wobble": 1}', ["--rig", "{rig}"], "unknown field 'wobble'"),
        (None, ["--target", "moon"], "invalid choice: 'moon'"),
        (None, ["--pairs", "0"], "--pairs must be at least 1"),
        (None, ["--board", "9by6"], "--board must be COLSxROWS"),
        (
            '{"distortion": [[-1.5, 0, 0, 0, 0], [-0.12, 0.05, 0, 0, 0]]}',
            ["--rig", "{rig}"],
            "'distortion' of the left camera [-1.5, 0.0, 0.0, 0.0, 0.0] does not invert",
        ),
        (None, ["--seed", "-1"], "--seed must be a non-negative integer, got -1"),
        (None, ["--verge-steps", "17"], "--verge-steps must be within -16..16"),
        (None, ["--verge-steps", "-17"], "--verge-steps must be within -16..16"),
        ('{"deg_per_step": 1.8}', ["--rig", "{rig}", "--verge-steps", "51"], "within -50..50"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    tmp_path: Path, make: str | None, extra: list[str], message: str
) -> None:
    rig = tmp_path / "rig.json"
    if make is not None:
        rig.write_text(make)
    args = [a.format(dir=tmp_path, rig=rig) for a in extra]
    result = _run("--out", str(tmp_path / "out"), *args)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr
    assert "Traceback" not in result.stderr and result.stdout == ""


def test_any_simulator_value_error_is_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A ValueError that no check above foresaw still becomes ``CliError`` (exit 2, one line)."""
    import hw.sim
    from backend.cli.main import main

    def refuse(*args: object, **kwargs: object) -> None:
        raise ValueError("the simulator\nrefuses")

    monkeypatch.setattr(hw.sim, "capture", refuse)
    assert main(["sim", "capture", "--out", str(tmp_path), "--pairs", "1"]) == 2
    captured = capsys.readouterr()
    assert captured.err == "vergecal: error: the simulator refuses\n" and captured.out == ""


def test_unwritable_output_is_one_line(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    result = _run("--out", str(blocker / "out"), "--pairs", "1")
    assert result.returncode == 2
    assert (
        result.stderr.startswith("vergecal: error: cannot write to")
        and result.stderr.count("\n") == 1
    )


def test_capture_writes_the_pairs_and_prints_json(tmp_path: Path) -> None:
    rig = tmp_path / "rig.json"
    # a quarter-size sensor with 4x the pixel pitch: the same field of view, 1/16 of the rays
    small = {"image_size": [323, 241], "pixel_size_um": 15.0, "baseline_m": 0.11}
    rig.write_text(json.dumps(small))
    out = tmp_path / "pairs"
    result = _run(
        "--out", str(out), "--rig", str(rig), "--pairs", "1", "--medium", "water",
        "--verge-steps", "-1", "--json",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["pairs"] == 1 and summary["image_size"] == [323, 241]
    truth = json.loads((out / "truth.json").read_text())
    assert truth["rig"]["baseline_m"] == 0.11 and truth["medium"] == "water"
    assert truth["verge_steps"] == -1
    assert (out / "left" / "0001.png").is_file() and (out / "right" / "0001.png").is_file()


def test_capture_into_an_earlier_capture_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "cap"
    (out / "left").mkdir(parents=True)
    (out / "left" / "0007.png").write_bytes(b"an earlier view")
    proc = subprocess.run(
        [VERGECAL, "sim", "capture", "--out", str(out), "--pairs", "1"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "already holds a capture" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert sorted(p.name for p in out.rglob("*")) == ["0007.png", "left"]
