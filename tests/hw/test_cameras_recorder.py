"""The recorder writes pairs folders that ``file://`` reads back exactly."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from hw.cameras import FramePair, find_pairs, open_source
from hw.cameras.pairs import FRAMES_COLUMNS
from hw.cameras.recorder import Recorder


def assert_same_pairs(written: list[FramePair], read: list[FramePair]) -> None:
    assert len(read) == len(written)
    for a, b in zip(written, read, strict=True):
        assert np.array_equal(a.left, b.left) and np.array_equal(a.right, b.right)
        assert a.left.shape == b.left.shape
        assert b.t_right == pytest.approx(a.t_right, abs=1e-6)
        assert b.verge_steps == a.verge_steps


def test_round_trip_from_the_simulator(tmp_path: Path) -> None:
    positions = iter([(0, 0), (-1, -1), (-2, 1)])
    out = tmp_path / "rec"
    with open_source("sim://?target=chessboard&scale=0.1", steps=lambda: next(positions)) as src:
        written = [src.read() for _ in range(3)]
    with Recorder(out) as recorder:
        names = [recorder.write(pair) for pair in written]
    assert names == ["0000", "0001", "0002"]
    assert [name for name, _, _ in find_pairs(out)] == names
    with open_source(f"file://{out}") as source:
        read = list(source)
    assert_same_pairs(written, read)
    with (out / "frames.csv").open() as stream:
        rows = list(csv.reader(stream))
    assert tuple(rows[0]) == FRAMES_COLUMNS
    assert rows[3][5:] == ["-2", "1"]


def test_round_trip_of_grey_pairs_without_steps(tmp_path: Path, opencv_pairs: Path) -> None:
    out = tmp_path / "rec"
    with open_source(f"file://{opencv_pairs}") as source, Recorder(out) as recorder:
        assert recorder.record(source, pairs=4) == 4
    with open_source(f"file://{opencv_pairs}") as source:
        originals = [source.read() for _ in range(4)]
    with open_source(f"file://{out}") as source:
        copies = list(source)
    for a, b in zip(originals, copies, strict=True):
        assert b.left.ndim == 2 and np.array_equal(a.left, b.left)
        assert b.verge_steps is None


def test_record_until_the_source_ends(tmp_path: Path, opencv_pairs: Path) -> None:
    out = tmp_path / "rec"
    with open_source(f"file://{opencv_pairs}") as source, Recorder(out) as recorder:
        assert recorder.record(source) == 13
        assert recorder.count == 13


def test_recorder_refuses_to_overwrite_a_recording(tmp_path: Path, opencv_pairs: Path) -> None:
    with open_source(f"file://{opencv_pairs}") as source, Recorder(tmp_path) as recorder:
        recorder.write(source.read())
    with pytest.raises(FileExistsError):
        Recorder(tmp_path)
    recorder.close()
    with pytest.raises(ValueError, match="closed"):
        blank = np.zeros((2, 2), np.uint8)
        recorder.write(FramePair(0, 0.0, 0.0, blank, blank))


def test_unwritable_folder(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(OSError):
        Recorder(blocker / "rec")
