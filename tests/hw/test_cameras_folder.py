"""``file://`` sources and ``find_pairs`` on real folders: the shared OpenCV pairs and made ones."""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from hw.cameras import SourceClosed, SourceError, find_pairs, open_source, scan_pairs
from hw.cameras.folder import FolderSource
from hw.cameras.images import to_frame


def image(value: int, size: tuple[int, int] = (32, 24), *, grey: bool = False) -> np.ndarray:
    """A (h, w, 3) or (h, w) uint8 test image with a value-dependent pattern."""
    w, h = size
    base = (np.arange(w * h).reshape(h, w) + value * 7) % 256
    img = base.astype(np.uint8)
    return img if grey else np.dstack([img, img // 2, 255 - img])


def make_folder(root: Path, names: list[str], *, layout: str = "subfolders") -> Path:
    for i, name in enumerate(names):
        if layout == "subfolders":
            left, right = root / "left" / f"{name}.png", root / "right" / f"{name}.png"
        else:
            left, right = root / f"left{name}.png", root / f"right{name}.png"
        left.parent.mkdir(parents=True, exist_ok=True)
        right.parent.mkdir(parents=True, exist_ok=True)
        assert cv2.imwrite(str(left), image(i))
        assert cv2.imwrite(str(right), image(i + 100))
    return root


def test_shared_opencv_pairs_side_by_side(opencv_pairs: Path) -> None:
    names = ["01", "02", "03", "04", "05", "06", "07", "08", "09", "11", "12", "13", "14"]
    assert [name for name, _, _ in find_pairs(opencv_pairs)] == names
    with open_source(f"file://{opencv_pairs}") as source:
        assert source.image_size == (640, 480)
        pairs = list(source)
        with pytest.raises(SourceClosed):
            source.read()
    assert [p.seq for p in pairs] == list(range(13))
    assert all(p.left.shape == (480, 640) and p.left.dtype == np.uint8 for p in pairs)
    expected = cv2.imread(str(opencv_pairs / "right11.jpg"), cv2.IMREAD_GRAYSCALE)
    assert expected is not None and np.array_equal(pairs[9].right, expected)
    assert all(p.verge_steps is None and p.skew_s == 0.0 for p in pairs)


def test_subfolders_sort_naturally_and_report_unmatched(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    make_folder(tmp_path, ["10", "2", "1", "img9", "img10"])
    assert cv2.imwrite(str(tmp_path / "left" / "orphan.png"), image(0))
    (tmp_path / "right" / "notes.txt").write_text("not an image")
    with caplog.at_level(logging.WARNING):
        source = open_source(f"file://{tmp_path}")
    assert isinstance(source, FolderSource)
    assert source.names == ["1", "2", "10", "img9", "img10"]
    assert source.unmatched == [tmp_path / "left" / "orphan.png"]
    assert "orphan.png" in caplog.text
    first = source.read()
    assert np.array_equal(first.left, image(2)) and np.array_equal(first.right, image(102))
    source.close()
    with pytest.raises(SourceClosed):
        source.read()


def test_duplicate_names_are_unmatched_not_guessed(tmp_path: Path) -> None:
    make_folder(tmp_path, ["01", "02"], layout="side_by_side")
    assert cv2.imwrite(str(tmp_path / "left01.jpg"), image(5))
    listing = scan_pairs(tmp_path)
    assert listing.layout == "side_by_side"
    assert [name for name, _, _ in listing.pairs] == ["02"]
    assert {p.name for p in listing.unmatched} == {"left01.jpg", "left01.png", "right01.png"}


def test_relative_folder_url(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    make_folder(tmp_path / "pairs", ["a"])
    monkeypatch.chdir(tmp_path)
    with open_source("file://pairs") as source:
        assert source.read().seq == 0


def test_empty_and_missing_folders(tmp_path: Path) -> None:
    assert find_pairs(tmp_path) == []
    assert scan_pairs(tmp_path).layout == "empty"
    with pytest.raises(SourceError, match="no image pairs"):
        open_source(f"file://{tmp_path}")
    with pytest.raises(SourceError, match="no such pairs folder"):
        open_source(f"file://{tmp_path}/missing")
    with pytest.raises(FileNotFoundError):
        find_pairs(tmp_path / "missing")


def test_corrupt_image_names_the_file_or_is_skipped(tmp_path: Path) -> None:
    make_folder(tmp_path, ["0", "1", "2"])
    (tmp_path / "right" / "1.png").write_bytes(b"\x89PNG\r\n\x1a\n this is not a PNG")
    with open_source(f"file://{tmp_path}") as source:
        source.read()
        with pytest.raises(SourceError, match=r"pair 1: cannot decode .*right/1\.png"):
            source.read()
    with open_source(f"file://{tmp_path}?skip_bad=1") as source:
        seqs_and_values = [(p.seq, int(p.left[0, 0, 0])) for p in source]
        assert isinstance(source, FolderSource)
        assert source.skipped == ["1"]
    assert seqs_and_values == [(0, image(0)[0, 0, 0]), (1, image(2)[0, 0, 0])]


def test_truncated_png_is_reported(tmp_path: Path) -> None:
    make_folder(tmp_path, ["0"])
    path = tmp_path / "left" / "0.png"
    path.write_bytes(path.read_bytes()[:60])
    with pytest.raises(SourceError, match=r"left/0\.png"):
        open_source(f"file://{tmp_path}")


def test_file_deleted_mid_run(tmp_path: Path) -> None:
    make_folder(tmp_path, ["0", "1"])
    with open_source(f"file://{tmp_path}") as source:
        source.read()
        (tmp_path / "left" / "1.png").unlink()
        with pytest.raises(SourceError, match=r"cannot read .*left/1\.png"):
            source.read()


def test_frame_size_change_is_an_error(tmp_path: Path) -> None:
    make_folder(tmp_path, ["0", "1"])
    for side in ("left", "right"):
        assert cv2.imwrite(str(tmp_path / side / "1.png"), image(1, (16, 16)))
    with open_source(f"file://{tmp_path}") as source:
        source.read()
        with pytest.raises(SourceError, match="frame size changed"):
            source.read()


def test_loop_restarts_and_seq_keeps_counting(tmp_path: Path) -> None:
    make_folder(tmp_path, ["0", "1"])
    with open_source(f"file://{tmp_path}?loop=1") as source:
        pairs = [source.read() for _ in range(5)]
    assert [p.seq for p in pairs] == [0, 1, 2, 3, 4]
    assert np.array_equal(pairs[4].left, pairs[0].left)


def test_fps_paces_reads(tmp_path: Path) -> None:
    make_folder(tmp_path, ["0", "1", "2"])
    with open_source(f"file://{tmp_path}?fps=40") as source:
        start = time.monotonic()
        list(source)
        assert time.monotonic() - start >= 2 / 40 * 0.9


def test_verge_steps_from_truth_and_steps_json(tmp_path: Path) -> None:
    make_folder(tmp_path, ["0001", "0002", "0003"])
    truth = {"verge_steps": -2, "views": [{"name": "0002", "verge_steps": [-1, -3]}]}
    (tmp_path / "truth.json").write_text(json.dumps(truth))
    with open_source(f"file://{tmp_path}") as source:
        assert [p.verge_steps for p in source] == [(-2, -2), (-1, -3), (-2, -2)]
    (tmp_path / "steps.json").write_text(json.dumps({"pairs": {"0003": 4}}))
    with open_source(f"file://{tmp_path}") as source:
        assert [p.verge_steps for p in source] == [(-2, -2), (-1, -3), (4, 4)]
    (tmp_path / "steps.json").write_text(json.dumps({"verge_steps": [1, 2]}))
    with open_source(f"file://{tmp_path}") as source:
        assert [p.verge_steps for p in source] == [(1, 2)] * 3


def test_malformed_metadata_is_a_source_error(tmp_path: Path) -> None:
    make_folder(tmp_path, ["0"])
    (tmp_path / "steps.json").write_text('{"verge_steps": "left"}')
    with pytest.raises(SourceError, match=r"steps\.json: verge_steps"):
        open_source(f"file://{tmp_path}")
    (tmp_path / "steps.json").write_text("{not json")
    with pytest.raises(SourceError, match=r"steps\.json: unreadable JSON"):
        open_source(f"file://{tmp_path}")


def test_to_frame_normalises_decoded_images() -> None:
    bgra = np.zeros((4, 5, 4), np.uint8)
    bgra[..., 2] = 200
    assert to_frame(bgra).shape == (4, 5, 3) and to_frame(bgra)[0, 0, 2] == 200
    deep = np.full((4, 5), 0xABCD, np.uint16)
    assert to_frame(deep).dtype == np.uint8 and to_frame(deep)[0, 0] == 0xAB
    assert to_frame(np.zeros((4, 5, 1), np.uint8)).shape == (4, 5)
    with pytest.raises(ValueError, match="pixel type"):
        to_frame(np.zeros((4, 5), np.float32))


@pytest.mark.parametrize(
    "names",
    [
        ["left01.jpg", "right01.jpg", "left2.png", "right2.png", "left10.jpg", "README.txt"],
        ["left/0002.png", "right/0002.png", "left/10.png", "right/10.png", "left/0003.png"],
        ["left/01.png", "left/01.jpg", "right/01.png", "left/.tmp.png", "right/x/02.png"],
        ["left01.jpg", "right01.jpg", "left/01.png", "right/01.png", "frames.csv"],
        ["corners/left01.npz", "notes.md"],
    ],
)
def test_match_names_lists_what_scan_pairs_finds(tmp_path: Path, names: list[str]) -> None:
    from hw.cameras.pairs import match_names

    for name in names:
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).touch()
    scanned = scan_pairs(tmp_path)
    matched = match_names(names)
    assert matched.layout == scanned.layout
    relative = [
        (n, str(a.relative_to(tmp_path)), str(b.relative_to(tmp_path))) for n, a, b in scanned.pairs
    ]
    assert matched.pairs == relative
    assert matched.unmatched == [str(p.relative_to(tmp_path)) for p in scanned.unmatched]
