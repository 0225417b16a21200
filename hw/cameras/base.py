"""The camera-source interface: ``FramePair``, ``StereoSource`` and the two errors.

Every backend (simulated rig, OpenCV captures, recorded folders, GigE) implements ``StereoSource``;
callers read synchronised pairs only through it and never see an OpenCV exception.
"""

from __future__ import annotations

import logging
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from hw.closing import Closing

log = logging.getLogger(__name__)

DEFAULT_TIMEOUT_S = 5.0


class SourceError(Exception):
    """The source cannot deliver: cannot open, device gone, no frame in time, garbage frames."""


class BadFrameError(SourceError):
    """One pair is garbage (wrong type, shape or size); the source itself may give a good next one.

    Raised by ``StereoSource.read`` for a pair that fails the image checks: a caller may count it
    and read on instead of reopening the cameras.
    """


class SourceClosed(Exception):  # noqa: N818 - the name the interface contract uses
    """No more pairs: the end of a file or folder source, or the source was closed."""


@dataclass(frozen=True)
class FramePair:
    """One synchronised stereo pair.

    Attributes:
        seq: 0, 1, 2, ... per source, in the order the pairs were read.
        t_left: capture time of the left image, seconds on the ``time.time()`` clock.
        t_right: capture time of the right image, seconds, same clock.
        left: (H, W, 3) uint8 BGR, or (H, W) uint8 grey.
        right: same shape and dtype as ``left``.
        verge_steps: (left, right) stepper positions at capture, logical steps (positive =
            outward); None if unknown.
    """

    seq: int
    t_left: float
    t_right: float
    left: np.ndarray
    right: np.ndarray
    verge_steps: tuple[int, int] | None = None

    @property
    def skew_s(self) -> float:
        """``t_right - t_left``, seconds (positive: the right image was taken later)."""
        return self.t_right - self.t_left


class Pacer:
    """Spaces calls of ``wait`` at least ``1 / fps`` seconds apart (monotonic clock).

    A late caller is not made to catch up with a burst: the next slot counts from now.
    """

    def __init__(self, fps: float) -> None:
        if fps < 0:
            raise ValueError(f"fps must be >= 0, got {fps}")
        self.period_s = 1.0 / fps if fps > 0 else 0.0
        self._next: float | None = None

    def wait(self) -> None:
        """Sleep until the next slot (no-op when fps is 0)."""
        if self.period_s <= 0:
            return
        now = time.monotonic()
        if self._next is not None and self._next > now:
            time.sleep(self._next - now)
            now = self._next
        self._next = now + self.period_s


class StereoSource(Closing, ABC):
    """A source of synchronised frame pairs; also a context manager and an iterable.

    Subclasses implement ``_read`` (one pair, as ``(t_left, t_right, left, right, verge_steps)``)
    and ``_close``; this class numbers the pairs, checks their images, paces to ``fps`` and turns
    ``read`` after ``close`` into ``SourceClosed``.

    Attributes:
        url: the URL the source was opened with.
        image_size: (w, h) pixels of every image of the source; (0, 0) until the first pair if
            the device does not report it.
        timeout_s: default read timeout, seconds (used when ``read`` gets ``timeout=None``).
        dropped: pairs the source captured but discarded (e.g. left/right skew too large).
    """

    url: str
    image_size: tuple[int, int]

    def __init__(self, url: str, *, fps: float = 0.0, timeout_s: float = DEFAULT_TIMEOUT_S) -> None:
        if timeout_s <= 0:
            raise ValueError(f"timeout must be > 0 seconds, got {timeout_s}")
        self.url = url
        self.timeout_s = timeout_s
        self.dropped = 0
        self._pacer = Pacer(fps)
        self._seq = 0
        self._closed = False
        self._size_checked = False
        self._lock = threading.Lock()

    @property
    def closed(self) -> bool:
        """True once ``close`` was called."""
        return self._closed

    def read(self, timeout: float | None = None) -> FramePair:
        """Block for the next pair.

        Args:
            timeout: seconds to wait for the cameras before giving up; None = ``timeout_s``.

        Returns:
            The next pair, ``seq`` one more than the previous one.

        Raises:
            SourceClosed: the source is closed or has no more pairs.
            SourceError: no pair within the timeout or a device is gone; ``BadFrameError`` (a
                ``SourceError``) when this pair is garbage and the next may be fine.
        """
        with self._lock:
            if self._closed:
                raise SourceClosed(f"{self.url}: source is closed")
            self._pacer.wait()
            t_left, t_right, left, right, steps = self._read(
                self.timeout_s if timeout is None else timeout
            )
            self._check_images(left, right)
            pair = FramePair(self._seq, t_left, t_right, left, right, steps)
            self._seq += 1
            return pair

    def close(self) -> None:
        """Release the devices; idempotent. Later ``read`` calls raise ``SourceClosed``."""
        if self._closed:
            return
        self._closed = True
        self._close()

    @abstractmethod
    def _read(
        self, timeout_s: float
    ) -> tuple[float, float, np.ndarray, np.ndarray, tuple[int, int] | None]:
        """Capture one pair: (t_left, t_right, left, right, verge_steps)."""

    def _close(self) -> None:
        """Release the backend's resources (called once)."""

    def _check_images(self, left: np.ndarray, right: np.ndarray) -> None:
        """Raise ``BadFrameError`` unless both images are uint8, same shape, of ``image_size``."""
        for side, image in (("left", left), ("right", right)):
            if image.dtype != np.uint8 or image.ndim not in (2, 3) or image.size == 0:
                raise BadFrameError(
                    f"{self.url}: garbage {side} frame (dtype {image.dtype}, shape {image.shape})"
                )
            if image.ndim == 3 and image.shape[2] != 3:
                raise BadFrameError(f"{self.url}: {side} frame has {image.shape[2]} channels")
        if left.shape != right.shape:
            raise BadFrameError(
                f"{self.url}: left and right frames differ in shape: {left.shape} vs {right.shape}"
            )
        size = (left.shape[1], left.shape[0])
        if size != self.image_size:
            if self._size_checked:
                raise BadFrameError(
                    f"{self.url}: frame size changed from {self.image_size} to {size} mid-stream"
                )
            if self.image_size != (0, 0):
                log.warning(
                    "%s: frames are %s, not the reported %s", self.url, size, self.image_size
                )
            self.image_size = size
        self._size_checked = True

    def __iter__(self) -> Iterator[FramePair]:
        """Yield pairs until the source ends or is closed (``SourceError`` propagates)."""
        while True:
            try:
                yield self.read()
            except SourceClosed:
                return

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.url!r})"
