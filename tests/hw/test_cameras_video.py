"""The OpenCV backend on real video files (MJPG in .avi) and real ``cv2.VideoCapture``s.

Live-camera behaviour (wall-clock stamps, a camera that hangs, a slow camera) is exercised by
wrapping real file captures: the source's code path is the live one, only ``grab()`` is slowed.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from hw.cameras import SourceClosed, SourceError, open_source
from hw.cameras.opencv import CameraSpec, CaptureLike, OpenCvSource, default_capture

SIZE = (64, 48)


def write_video(path: Path, *, fps: float, frames: int, size: tuple[int, int] = SIZE) -> Path:
    """An MJPG .avi whose frame i is uniformly grey with value 10 * i."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), fps, size)
    assert writer.isOpened()
    for i in range(frames):
        writer.write(np.full((size[1], size[0], 3), 10 * i, np.uint8))
    writer.release()
    return path


def grey_level(frame: np.ndarray) -> int:
    return round(float(frame.mean()) / 10.0)


@pytest.fixture
def pair_of_videos(tmp_path: Path) -> tuple[Path, Path]:
    return (
        write_video(tmp_path / "left.avi", fps=10, frames=6),
        write_video(tmp_path / "right.avi", fps=10, frames=6),
    )


def test_video_pair_reads_every_frame_then_closes(pair_of_videos: tuple[Path, Path]) -> None:
    left, right = pair_of_videos
    before = time.time()
    with open_source(f"video://{left},{right}") as source:
        assert source.image_size == SIZE
        pairs = list(source)
        with pytest.raises(SourceClosed, match="end of video"):
            source.read()
    assert [p.seq for p in pairs] == list(range(6))
    assert [grey_level(p.left) for p in pairs] == list(range(6))
    assert [grey_level(p.right) for p in pairs] == list(range(6))
    assert all(p.left.shape == (48, 64, 3) and p.left.dtype == np.uint8 for p in pairs)
    # Stream positions on the time.time() clock: 0.1 s apart, starting at the open.
    assert pairs[0].t_left >= before
    assert np.allclose(np.diff([p.t_left for p in pairs]), 0.1, atol=1e-3)
    assert all(abs(p.skew_s) < 1e-6 for p in pairs)


def test_skew_from_stream_positions_and_dropping(tmp_path: Path) -> None:
    left = write_video(tmp_path / "left.avi", fps=10, frames=8)
    right = write_video(tmp_path / "right.avi", fps=12.5, frames=8)
    with open_source(f"video://{left},{right}") as source:
        skews = [p.skew_s for p in source]
    # Frame n: left at 0.1 n s, right at 0.08 n s.
    assert np.allclose(skews, [-0.02 * n for n in range(8)], atol=1e-3)
    with open_source(f"video://{left},{right}?max_skew_ms=50") as source:
        kept = list(source)
        assert source.dropped == 5
    assert [grey_level(p.left) for p in kept] == [0, 1, 2]
    assert [p.seq for p in kept] == [0, 1, 2]


def test_loop_continues_the_clock(pair_of_videos: tuple[Path, Path]) -> None:
    left, right = pair_of_videos
    with open_source(f"video://{left},{right}?loop=1") as source:
        pairs = [source.read() for _ in range(14)]
    assert [grey_level(p.left) for p in pairs] == [*range(6), *range(6), 0, 1]
    assert np.allclose(np.diff([p.t_left for p in pairs]), 0.1, atol=1e-3)


def test_videos_of_different_lengths_end_at_the_shorter(tmp_path: Path) -> None:
    left = write_video(tmp_path / "left.avi", fps=10, frames=3)
    right = write_video(tmp_path / "right.avi", fps=10, frames=5)
    with open_source(f"opencv://?left={left}&right={right}") as source:
        assert len(list(source)) == 3


def test_different_frame_sizes_are_refused(tmp_path: Path) -> None:
    left = write_video(tmp_path / "left.avi", fps=10, frames=2)
    right = write_video(tmp_path / "right.avi", fps=10, frames=2, size=(32, 24))
    with pytest.raises(SourceError, match="frame sizes differ"):
        open_source(f"video://{left},{right}")


def test_a_file_that_is_not_a_video(tmp_path: Path, pair_of_videos: tuple[Path, Path]) -> None:
    bad = tmp_path / "bad.avi"
    bad.write_bytes(b"RIFF" + b"\0" * 200)
    with pytest.raises(SourceError, match=r"right video .*bad\.avi: cannot open"):
        open_source(f"video://{pair_of_videos[0]},{bad}")


class SlowCapture:
    """A real capture whose ``grab()`` first waits ``delay_s`` or, if ``gate`` is given, until
    the gate is set (a camera that stops sending)."""

    def __init__(
        self, capture: CaptureLike, *, delay_s: float = 0.0, gate: threading.Event | None = None
    ):
        self._capture, self.delay_s, self.gate = capture, delay_s, gate

    def grab(self) -> bool:
        if self.gate is not None:
            self.gate.wait()
        time.sleep(self.delay_s)
        return self._capture.grab()

    def isOpened(self) -> bool:  # noqa: N802 - OpenCV's name
        return self._capture.isOpened()

    def retrieve(self) -> tuple[bool, object]:
        return self._capture.retrieve()

    def get(self, prop: int) -> float:
        return self._capture.get(prop)

    def set(self, prop: int, value: float) -> bool:
        return self._capture.set(prop, value)

    def release(self) -> None:
        self._capture.release()


def test_wall_clock_skew_of_a_slow_right_camera(pair_of_videos: tuple[Path, Path]) -> None:
    def factory(spec: CameraSpec) -> CaptureLike:
        capture = default_capture(spec)
        return SlowCapture(capture, delay_s=0.03) if spec.side == "right" else capture

    left, right = pair_of_videos
    url = f"video://{left},{right}?clock=wall"
    with open_source(url, capture_factory=factory) as source:
        pairs = [source.read() for _ in range(3)]
        assert isinstance(source, OpenCvSource)
        assert source.last_skew_s == pairs[-1].skew_s
    assert all(p.skew_s >= 0.03 for p in pairs)
    assert pairs[1].t_left > pairs[0].t_right  # stamped as grab() returns, in order

    with open_source(f"{url}&max_skew_ms=10", capture_factory=factory) as source:
        with pytest.raises(SourceClosed):  # every pair is too skewed; the videos end
            source.read()
        assert source.dropped == 6


def test_a_camera_that_stops_gives_a_source_error_not_a_hang(
    pair_of_videos: tuple[Path, Path],
) -> None:
    gate = threading.Event()

    def factory(spec: CameraSpec) -> CaptureLike:
        capture = default_capture(spec)
        return SlowCapture(capture, gate=gate) if spec.side == "left" else capture

    left, right = pair_of_videos
    source = open_source(f"video://{left},{right}?clock=wall&timeout=0.2", capture_factory=factory)
    try:
        with pytest.raises(SourceError, match=r"no frame within 0\.2 s"):
            source.read()
        with pytest.raises(SourceError, match="must be reopened"):
            source.read(timeout=10)  # broken at once, no second wait
    finally:
        source.close()
        gate.set()  # let the stuck worker thread finish
    with pytest.raises(SourceClosed):
        source.read()


def test_garbage_frames_are_source_errors(pair_of_videos: tuple[Path, Path]) -> None:
    class EmptyFrames(SlowCapture):
        def retrieve(self) -> tuple[bool, object]:
            return True, np.zeros((0, 0, 3), np.uint8)

    class FloatFrames(SlowCapture):
        def retrieve(self) -> tuple[bool, object]:
            return True, np.zeros((48, 64, 3), np.float32)

    left, right = pair_of_videos
    for wrapper, message in ((EmptyFrames, "empty frame"), (FloatFrames, "garbage frame")):

        def factory(spec: CameraSpec, wrapper: type[SlowCapture] = wrapper) -> CaptureLike:
            capture = default_capture(spec)
            return wrapper(capture) if spec.side == "right" else capture

        with open_source(f"video://{left},{right}", capture_factory=factory) as source:
            with pytest.raises(SourceError, match=f"right video .*: {message}"):
                source.read()


def test_opencv_exceptions_become_source_errors(pair_of_videos: tuple[Path, Path]) -> None:
    class Exploding(SlowCapture):
        def grab(self) -> bool:
            raise cv2.error("driver exploded")

    def factory(spec: CameraSpec) -> CaptureLike:
        return Exploding(default_capture(spec))

    left, right = pair_of_videos
    with open_source(f"video://{left},{right}", capture_factory=factory) as source:
        with pytest.raises(SourceError, match="OpenCV failed while capturing"):
            source.read()


def test_driver_timestamps_are_moved_onto_the_wall_clock(
    pair_of_videos: tuple[Path, Path],
) -> None:
    class V4l2Stamps(SlowCapture):
        """Reports buffer timestamps as V4L2 does: CLOCK_MONOTONIC ms, here 0.5 s old."""

        def get(self, prop: int) -> float:
            if prop == cv2.CAP_PROP_POS_MSEC:
                return (time.monotonic() - 0.5) * 1000.0
            return super().get(prop)

    def factory(spec: CameraSpec) -> CaptureLike:
        return V4l2Stamps(default_capture(spec))

    left, right = pair_of_videos
    with open_source(f"video://{left},{right}?clock=driver", capture_factory=factory) as source:
        before = time.time()
        pair = source.read()
        after = time.time()
    # Stamped 0.5 s before the grab, which happened between before and after.
    assert before - 0.5 - 0.01 <= pair.t_left <= pair.t_right <= after - 0.5 + 0.01


def test_driver_clock_without_driver_stamps_falls_back_to_wall(
    pair_of_videos: tuple[Path, Path],
) -> None:
    left, right = pair_of_videos
    with open_source(f"video://{left},{right}?clock=driver") as source:
        before = time.time()
        pairs = [source.read() for _ in range(3)]
    assert all(p.t_left >= before for p in pairs)  # position 0 of a file is no timestamp
    assert pairs[0].t_left <= pairs[1].t_left <= pairs[2].t_left
