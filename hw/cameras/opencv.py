"""``v4l2://``, ``video://`` and ``opencv://``: two ``cv2.VideoCapture``s, one per camera.

URL forms (first = left camera, second = right camera):

- ``v4l2://0,1`` (device indices) or ``v4l2:///dev/video0,/dev/video2`` (device paths, e.g. the
  stable ``/dev/v4l/by-id/...`` links);
- ``video:///abs/left.avi,/abs/right.avi`` or ``video://rel/left.avi,rel/right.avi``;
- ``opencv://?left=CAP&right=CAP`` with any two strings ``cv2.VideoCapture`` opens, e.g. RTSP
  URLs (percent-encode ``&`` and ``?`` inside them); an existing file path counts as a file.

Software synchronisation: both cameras ``grab()`` back to back on one worker thread, then both
``retrieve()``. V4L2 cameras are stamped with their driver's buffer timestamps, network streams
with ``time.time()`` as each ``grab()`` returns, video files with their stream positions
(``CAP_PROP_POS_MSEC``) added to the time the source was opened (option ``clock``).
Options: ``fps``, ``timeout``, ``open_timeout``, ``max_skew_ms``, ``loop``, ``clock``, ``width``,
``height``, ``fourcc``, ``buffersize``, ``api`` (see ``docs/cameras.md``).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import cv2
import numpy as np

from hw.cameras.base import (
    DEFAULT_TIMEOUT_S,
    BadFrameError,
    SourceClosed,
    SourceError,
    StereoSource,
)
from hw.cameras.images import to_frame
from hw.cameras.urls import SourceUrl
from hw.cameras.worker import DeviceWorker, WorkerTimeoutError

log = logging.getLogger(__name__)

OPTIONS = (
    "fps",
    "timeout",
    "open_timeout",
    "max_skew_ms",
    "loop",
    "clock",
    "width",
    "height",
    "fourcc",
    "buffersize",
    "api",
)
APIS = {
    "any": cv2.CAP_ANY,
    "ffmpeg": cv2.CAP_FFMPEG,
    "v4l2": cv2.CAP_V4L2,
    "gstreamer": cv2.CAP_GSTREAMER,
}
DEFAULT_OPEN_TIMEOUT_S = 20.0
CLOCKS = ("auto", "wall", "stream", "driver")
MAX_DRIVER_AGE_S = 5.0  # a driver timestamp further than this from now is not CLOCK_MONOTONIC


class CaptureLike(Protocol):
    """The part of ``cv2.VideoCapture`` this backend uses."""

    def isOpened(self) -> bool: ...  # noqa: N802 - OpenCV's name
    def grab(self) -> bool: ...
    def retrieve(self) -> tuple[bool, Any]: ...
    def get(self, prop: int) -> float: ...
    def set(self, prop: int, value: float) -> bool: ...
    def release(self) -> None: ...


@dataclass(frozen=True)
class CameraSpec:
    """One camera of the pair.

    Attributes:
        side: ``"left"`` or ``"right"``.
        target: device index, device path, file path or capture URL.
        kind: ``"device"`` (V4L2), ``"stream"`` (network URL) or ``"file"`` (video file).
        api: OpenCV capture API preference (``cv2.CAP_*``).
    """

    side: str
    target: int | str
    kind: str
    api: int = cv2.CAP_ANY

    @property
    def label(self) -> str:
        """``"left camera /dev/video0"`` and the like, for messages."""
        noun = "video" if self.kind == "file" else "camera"
        return f"{self.side} {noun} {self.target}"


CaptureFactory = Callable[[CameraSpec], CaptureLike]


def default_capture(spec: CameraSpec) -> CaptureLike:
    """``cv2.VideoCapture(spec.target, spec.api)``."""
    capture: CaptureLike = cv2.VideoCapture(spec.target, spec.api)
    return capture


@dataclass(frozen=True)
class CaptureSettings:
    """Properties set on both captures after opening (None = leave the driver's default).

    Attributes:
        width: frame width, pixels.
        height: frame height, pixels.
        fourcc: pixel format of a USB camera, e.g. ``"MJPG"`` (needed for 2 x 1280x960 on USB 2).
        camera_fps: frame rate asked of the camera (not pacing: see the source's ``fps``).
        buffersize: driver buffer count; 1 keeps live frames fresh where the driver honours it.
    """

    width: int | None = None
    height: int | None = None
    fourcc: str | None = None
    camera_fps: float | None = None
    buffersize: int | None = None

    def apply(self, capture: CaptureLike, label: str) -> None:
        """Set each given property; a property the driver refuses is logged, not fatal."""
        wanted: list[tuple[str, int, float]] = []
        if self.fourcc is not None:
            wanted.append(("fourcc", cv2.CAP_PROP_FOURCC, cv2.VideoWriter.fourcc(*self.fourcc)))
        if self.width is not None:
            wanted.append(("width", cv2.CAP_PROP_FRAME_WIDTH, self.width))
        if self.height is not None:
            wanted.append(("height", cv2.CAP_PROP_FRAME_HEIGHT, self.height))
        if self.camera_fps is not None:
            wanted.append(("camera fps", cv2.CAP_PROP_FPS, self.camera_fps))
        if self.buffersize is not None:
            wanted.append(("buffersize", cv2.CAP_PROP_BUFFERSIZE, self.buffersize))
        for name, prop, value in wanted:
            if not capture.set(prop, value):
                log.warning("%s: the driver refused %s = %s", label, name, value)


class _Camera:
    """One opened capture and its clock state (used only on the worker thread).

    Clocks: ``wall`` = ``time.time()`` as ``grab()`` returns; ``stream`` = the stream position
    (``CAP_PROP_POS_MSEC``, seconds from the start, loops added; the source adds its open time);
    ``driver`` = the V4L2 buffer timestamp (``CAP_PROP_POS_MSEC`` of a V4L2 capture, the kernel's
    CLOCK_MONOTONIC) moved onto the ``time.time()`` clock, falling back to ``wall`` if it is
    missing or implausible.
    """

    def __init__(self, spec: CameraSpec, capture: CaptureLike, *, clock: str) -> None:
        self.spec = spec
        self.capture = capture
        self.clock = clock
        fps = capture.get(cv2.CAP_PROP_FPS)
        self.period_s = 1.0 / fps if fps and np.isfinite(fps) and fps > 0 else 0.0
        self.offset_s = 0.0  # added to stream positions: earlier loops' durations
        self.last_pos_s = 0.0

    def size(self) -> tuple[int, int]:
        return (
            int(self.capture.get(cv2.CAP_PROP_FRAME_WIDTH)),
            int(self.capture.get(cv2.CAP_PROP_FRAME_HEIGHT)),
        )

    def grab(self) -> tuple[bool, float]:
        """``grab()`` and the capture time in seconds (see the class docstring for the clocks)."""
        ok = bool(self.capture.grab())
        now = time.time()
        if self.clock == "wall" or not ok:
            return ok, now
        position_s = self.capture.get(cv2.CAP_PROP_POS_MSEC) / 1000.0
        if self.clock == "stream":
            self.last_pos_s = position_s
            return ok, self.offset_s + position_s
        stamp = position_s + now - time.monotonic()
        if position_s > 0 and abs(stamp - now) < MAX_DRIVER_AGE_S:
            return ok, stamp
        log.warning("%s: no usable driver timestamp; using the wall clock", self.spec.label)
        self.clock = "wall"
        return ok, now

    def rewind(self) -> None:
        self.offset_s += self.last_pos_s + self.period_s
        self.last_pos_s = 0.0
        if not self.capture.set(cv2.CAP_PROP_POS_FRAMES, 0):
            raise SourceError(f"{self.spec.label}: cannot rewind to loop")

    def retrieve(self) -> np.ndarray:
        ok, frame = self.capture.retrieve()
        if not ok or frame is None or getattr(frame, "size", 0) == 0:
            raise SourceError(f"{self.spec.label}: empty frame (the device delivered no image)")
        try:
            return to_frame(np.asarray(frame))
        except ValueError as exc:
            raise BadFrameError(f"{self.spec.label}: garbage frame: {exc}") from None


class OpenCvSource(StereoSource):
    """Two OpenCV captures, software-synchronised (see the module docstring).

    Attributes:
        left_spec, right_spec: the two cameras.
        max_skew_s: pairs with ``|skew_s|`` above this are dropped (``dropped``); None = keep all.
        loop: video files start over at their end instead of raising ``SourceClosed``.
        last_skew_s: skew of the last captured pair (kept or dropped), seconds.
    """

    def __init__(
        self,
        left: CameraSpec,
        right: CameraSpec,
        *,
        url: str | None = None,
        fps: float = 0.0,
        timeout_s: float = DEFAULT_TIMEOUT_S,
        open_timeout_s: float = DEFAULT_OPEN_TIMEOUT_S,
        max_skew_ms: float | None = None,
        loop: bool = False,
        clock: str = "auto",
        settings: CaptureSettings | None = None,
        capture_factory: CaptureFactory | None = None,
    ) -> None:
        """Open both cameras; raises ``SourceError`` if either cannot be opened in time.

        Args:
            left: the left camera.
            right: the right camera.
            url: the URL to report.
            fps: pairs per second to pace to (0 = as fast as the cameras deliver).
            timeout_s: default read timeout, seconds.
            open_timeout_s: how long opening both cameras may take, seconds.
            max_skew_ms: drop pairs whose left/right skew exceeds this, milliseconds.
            loop: loop video files.
            clock: how pairs are stamped: ``"auto"`` (``stream`` for files, ``driver`` for
                V4L2 devices, ``wall`` for network streams), ``"wall"``, ``"stream"`` or
                ``"driver"`` (see ``_Camera``).
            settings: capture properties to set after opening.
            capture_factory: opens one camera (default ``cv2.VideoCapture(target, api)``).
        """
        super().__init__(
            url or f"opencv://?left={left.target}&right={right.target}",
            fps=fps,
            timeout_s=timeout_s,
        )
        if clock not in CLOCKS:
            raise ValueError(f"clock must be one of {CLOCKS}, got {clock!r}")
        self.left_spec, self.right_spec = left, right
        self.max_skew_s = max_skew_ms / 1000.0 if max_skew_ms else None
        self.loop = loop
        self.last_skew_s = 0.0
        self._clock = clock
        self._factory = capture_factory or default_capture
        self._settings = settings or CaptureSettings()
        self._t0 = time.time()
        self._broken: str | None = None
        self._cameras: list[_Camera] = []
        self._worker = DeviceWorker(f"cameras {self.url}")
        try:
            self._cameras = self._worker.call(self._open_both, open_timeout_s)
        except WorkerTimeoutError:
            self._worker.close()
            raise SourceError(
                f"{self.url}: the cameras did not open within {open_timeout_s:g} s"
            ) from None
        except BaseException:
            self._worker.close()
            raise
        sizes = {camera.size() for camera in self._cameras}
        if len(sizes) > 1:
            self._worker.close(self._release)
            raise SourceError(
                f"{self.url}: left and right frame sizes differ ({' vs '.join(map(str, sizes))}); "
                "set width= and height="
            )
        self.image_size = sizes.pop()

    def _open_one(self, spec: CameraSpec) -> _Camera:
        if spec.kind == "file" and not Path(str(spec.target)).is_file():
            raise SourceError(f"{spec.label}: no such file")
        try:
            capture = self._factory(spec)
            opened = capture.isOpened()
        except cv2.error as exc:
            raise SourceError(f"{spec.label}: cannot open: {exc}") from None
        if not opened:
            capture.release()
            hint = {
                "device": "is it plugged in (ls /dev/video*) and readable (group video)?",
                "stream": "check the URL, the network and the camera's stream settings",
                "file": "not a video OpenCV can decode",
            }[spec.kind]
            raise SourceError(f"{spec.label}: cannot open ({hint})")
        if spec.kind != "file":
            self._settings.apply(capture, spec.label)
        clock = self._clock
        if clock == "auto":
            clock = {"file": "stream", "device": "driver", "stream": "wall"}[spec.kind]
        return _Camera(spec, capture, clock=clock)

    def _open_both(self) -> list[_Camera]:
        left = self._open_one(self.left_spec)
        try:
            return [left, self._open_one(self.right_spec)]
        except BaseException:
            left.capture.release()
            raise

    def _grab_both(self) -> tuple[bool, float, bool, float]:
        left, right = self._cameras
        ok_left, t_left = left.grab()
        ok_right, t_right = right.grab()
        return ok_left, t_left, ok_right, t_right

    def _capture_pair(self) -> tuple[float, float, np.ndarray, np.ndarray]:
        """Worker side: grab both back to back, then retrieve both."""
        try:
            ok_left, t_left, ok_right, t_right = self._grab_both()
            if not (ok_left and ok_right):
                failed = [
                    c.spec
                    for c, ok in zip(self._cameras, (ok_left, ok_right), strict=True)
                    if not ok
                ]
                if all(spec.kind == "file" for spec in failed):
                    if not self.loop:
                        raise SourceClosed(f"{self.url}: end of video ({failed[0].label})")
                    for camera in self._cameras:
                        camera.rewind()
                    ok_left, t_left, ok_right, t_right = self._grab_both()
                if not (ok_left and ok_right):
                    label = self._cameras[0 if not ok_left else 1].spec.label
                    raise SourceError(f"{label}: stopped delivering frames (grab failed)")
            left, right = (camera.retrieve() for camera in self._cameras)
        except cv2.error as exc:
            raise SourceError(f"{self.url}: OpenCV failed while capturing: {exc}") from None
        if self._cameras[0].clock == "stream":
            t_left += self._t0
        if self._cameras[1].clock == "stream":
            t_right += self._t0
        return t_left, t_right, left, right

    def _read(
        self, timeout_s: float
    ) -> tuple[float, float, np.ndarray, np.ndarray, tuple[int, int] | None]:
        deadline = time.monotonic() + timeout_s
        while True:
            if self._broken is not None:
                raise SourceError(self._broken)
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise SourceError(
                    f"{self.url}: no pair within {timeout_s:g} s with skew <= "
                    f"{(self.max_skew_s or 0) * 1000:g} ms ({self.dropped} dropped so far)"
                )
            try:
                t_left, t_right, left, right = self._worker.call(self._capture_pair, remaining)
            except WorkerTimeoutError:
                self._broken = (
                    f"{self.url}: no frame within {timeout_s:g} s: a camera stopped or hangs "
                    "(the source must be reopened)"
                )
                raise SourceError(self._broken) from None
            self.last_skew_s = t_right - t_left
            if self.max_skew_s is not None and abs(self.last_skew_s) > self.max_skew_s:
                self.dropped += 1
                log.debug("%s: dropped a pair, skew %.1f ms", self.url, self.last_skew_s * 1e3)
                continue
            return t_left, t_right, left, right, None

    def _release(self) -> None:
        for camera in self._cameras:
            camera.capture.release()

    def _close(self) -> None:
        self._worker.close(self._release)


def _device(target: str) -> int | str:
    return int(target) if target.isdigit() else target


def _specs(url: SourceUrl, api: int) -> tuple[CameraSpec, CameraSpec]:
    if url.scheme == "v4l2":
        left, right = url.split_targets(2, what="device indices or paths")
        api = cv2.CAP_V4L2 if api == cv2.CAP_ANY else api
        return (
            CameraSpec("left", _device(left), "device", api),
            CameraSpec("right", _device(right), "device", api),
        )
    if url.scheme == "video":
        left, right = url.split_targets(2, what="video file paths")
        return CameraSpec("left", left, "file", api), CameraSpec("right", right, "file", api)
    if url.targets.strip():
        raise ValueError(f"{url.url!r}: opencv:// takes its cameras as ?left=...&right=...")
    specs = []
    for side in ("left", "right"):
        target = url.get_str(side)
        if not target:
            raise ValueError(f"{url.url!r}: opencv:// needs both left= and right= options")
        kind = "file" if Path(target).is_file() else "device" if target.isdigit() else "stream"
        specs.append(CameraSpec(side, _device(target), kind, api))
    return specs[0], specs[1]


def open_url(url: SourceUrl, **kwargs: Any) -> OpenCvSource:
    """``v4l2://``, ``video://`` or ``opencv://`` -> ``OpenCvSource`` (keyword arguments override
    the URL's options; ``capture_factory=`` and ``settings=`` only as keyword arguments)."""
    left, right, options = _parse(url)
    options.update(kwargs)
    return OpenCvSource(left, right, url=url.url, **options)


def check_url(url: SourceUrl) -> None:
    """Raise ``ValueError`` if ``open_url`` would refuse ``url`` as malformed; opens nothing."""
    _parse(url)


def _parse(url: SourceUrl) -> tuple[CameraSpec, CameraSpec, dict[str, Any]]:
    known = (*OPTIONS, "left", "right") if url.scheme == "opencv" else OPTIONS
    url.check_options(known)
    api = APIS[url.get_choice("api", APIS, "any")]
    left, right = _specs(url, api)
    fourcc = url.get_str("fourcc")
    if fourcc is not None and len(fourcc) != 4:
        raise ValueError(f"{url.url!r}: fourcc must be 4 characters, e.g. MJPG")
    width, height = url.get_int("width", 0, minimum=1), url.get_int("height", 0, minimum=1)
    buffersize = url.get_int("buffersize", 0, minimum=1)
    options: dict[str, Any] = {
        "fps": url.get_float("fps", 0.0, minimum=0.0),
        "timeout_s": url.get_float("timeout", DEFAULT_TIMEOUT_S, minimum=1e-3),
        "open_timeout_s": url.get_float("open_timeout", DEFAULT_OPEN_TIMEOUT_S, minimum=1e-3),
        "max_skew_ms": url.get_float("max_skew_ms", 0.0, minimum=0.0) or None,
        "loop": url.get_bool("loop", False),
        "clock": url.get_choice("clock", CLOCKS, "auto"),
        "settings": CaptureSettings(
            width or None, height or None, fourcc, None, buffersize or None
        ),
    }
    return left, right, options
