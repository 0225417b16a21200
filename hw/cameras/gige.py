"""``aravis://``: two GigE Vision cameras (e.g. AVT Mako G125C) through Aravis (optional).

URL: ``aravis://LEFT,RIGHT`` where each camera is an Aravis device id (as ``arv-tool-0.8``
lists them, e.g. ``Allied%20Vision%20Technologies-50-0503329112``) or an index into the device
list (``aravis://0,1``). Options: ``trigger`` (``software``: both cameras triggered back to back
by the host, the default; ``line1``: an external hardware trigger on Line1, e.g. from the
microcontroller; ``free``: free-running, paired by timestamp), ``pixel_format`` (e.g. ``Mono8``,
``BayerRG8``), ``exposure_us``, ``gain_db``, ``camera_fps``, ``max_skew_ms``, ``fps``, ``timeout``,
``buffers``.

Needs Aravis 0.8 and PyGObject (see ``docs/cameras.md``); without them opening raises
``SourceError`` saying what to install. Not tested here: no GigE cameras on the build machine.
"""

from __future__ import annotations

import logging
import time
from typing import Any

import cv2
import numpy as np

from hw.cameras.base import DEFAULT_TIMEOUT_S, BadFrameError, SourceError, StereoSource
from hw.cameras.urls import SourceUrl

log = logging.getLogger(__name__)

OPTIONS = (
    "trigger",
    "pixel_format",
    "exposure_us",
    "gain_db",
    "camera_fps",
    "max_skew_ms",
    "fps",
    "timeout",
    "buffers",
)
TRIGGERS = ("software", "line1", "free")
INSTALL_HINT = (
    "aravis:// needs Aravis 0.8 with its GObject bindings: on Debian/Ubuntu "
    "`apt-get install gir1.2-aravis-0.8 aravis-tools` and PyGObject in the virtual environment "
    "(`pip install PyGObject`, which needs libgirepository1.0-dev and libcairo2-dev)"
)
# GenICam pixel format -> OpenCV conversion (OpenCV names Bayer patterns one pixel further on).
_MONO8 = 0x01080001
_CONVERSIONS = {
    0x01080008: cv2.COLOR_BayerGB2BGR,  # BayerGR8
    0x01080009: cv2.COLOR_BayerBG2BGR,  # BayerRG8
    0x0108000A: cv2.COLOR_BayerGR2BGR,  # BayerGB8
    0x0108000B: cv2.COLOR_BayerRG2BGR,  # BayerBG8
    0x02180014: cv2.COLOR_RGB2BGR,  # RGB8
    0x02180015: None,  # BGR8
}


def _aravis() -> Any:
    """The ``Aravis`` GObject module, or ``SourceError`` with the install hint."""
    try:
        import gi

        gi.require_version("Aravis", "0.8")
        from gi.repository import Aravis
    except (ImportError, ValueError) as exc:
        raise SourceError(f"{INSTALL_HINT} ({exc})") from None
    return Aravis


class _GigeCamera:
    """One camera, its stream and the buffers it cycles through."""

    def __init__(self, aravis: Any, side: str, device_id: str | None, options: dict[str, Any]):
        self.side, self.aravis = side, aravis
        self.label = f"{side} camera {device_id}"
        try:
            self.camera = aravis.Camera.new(device_id)
            if options["pixel_format"]:
                self.camera.set_pixel_format_from_string(options["pixel_format"])
            if options["exposure_us"] is not None:
                self.camera.set_exposure_time(options["exposure_us"])
            if options["gain_db"] is not None:
                self.camera.set_gain(options["gain_db"])
            if options["camera_fps"] is not None:
                self.camera.set_frame_rate(options["camera_fps"])
            if options["trigger"] == "software":
                self.camera.set_trigger("Software")
            elif options["trigger"] == "line1":
                self.camera.set_trigger("Line1")
            self.stream = self.camera.create_stream(None, None)
            payload = self.camera.get_payload()
            for _ in range(options["buffers"]):
                self.stream.push_buffer(aravis.Buffer.new_allocate(payload))
            self.camera.start_acquisition()
        except Exception as exc:  # GLib.Error and friends
            raise SourceError(f"{self.label}: cannot open: {exc}") from None

    def trigger(self) -> None:
        self.camera.software_trigger()

    def pop(self, timeout_s: float) -> tuple[float, np.ndarray]:
        """The next image and its host timestamp (seconds, ``time.time()`` clock)."""
        buffer = self.stream.timeout_pop_buffer(max(1, int(timeout_s * 1e6)))
        if buffer is None:
            raise SourceError(f"{self.label}: no frame within {timeout_s:g} s (camera gone?)")
        try:
            if buffer.get_status() != self.aravis.BufferStatus.SUCCESS:
                raise BadFrameError(f"{self.label}: incomplete frame ({buffer.get_status()})")
            width, height = buffer.get_image_width(), buffer.get_image_height()
            fmt = buffer.get_image_pixel_format()
            data = np.frombuffer(buffer.get_data(), dtype=np.uint8)
            stamp_ns = buffer.get_system_timestamp()
            t = stamp_ns * 1e-9 if stamp_ns else time.time()
            image: np.ndarray
            if fmt == _MONO8:
                image = data[: width * height].reshape(height, width).copy()
            elif fmt in _CONVERSIONS:
                channels = 3 if fmt >= 0x02000000 else 1
                raw = data[: width * height * channels].reshape(height, width, channels)
                code = _CONVERSIONS[fmt]
                image = raw.copy() if code is None else cv2.cvtColor(raw, code)
            else:
                raise SourceError(f"{self.label}: unsupported pixel format 0x{fmt:08x}")
            return t, image
        finally:
            self.stream.push_buffer(buffer)

    def close(self) -> None:
        try:
            self.camera.stop_acquisition()
        except Exception as exc:
            log.warning("%s: stopping acquisition failed: %s", self.label, exc)


class AravisSource(StereoSource):
    """Two GigE cameras, triggered together or paired by their host timestamps.

    Attributes:
        trigger: ``software``, ``line1`` or ``free``.
        max_skew_s: pairs further apart than this are re-paired (the older image is dropped and
            counted in ``dropped``), seconds.
    """

    def __init__(
        self,
        left_id: str | None,
        right_id: str | None,
        *,
        url: str,
        trigger: str = "software",
        pixel_format: str | None = None,
        exposure_us: float | None = None,
        gain_db: float | None = None,
        camera_fps: float | None = None,
        max_skew_ms: float = 5.0,
        buffers: int = 4,
        fps: float = 0.0,
        timeout_s: float = DEFAULT_TIMEOUT_S,
    ) -> None:
        super().__init__(url, fps=fps, timeout_s=timeout_s)
        aravis = _aravis()
        self.trigger = trigger
        self.max_skew_s = max_skew_ms / 1000.0
        options = {
            "trigger": trigger,
            "pixel_format": pixel_format,
            "exposure_us": exposure_us,
            "gain_db": gain_db,
            "camera_fps": camera_fps,
            "buffers": buffers,
        }
        self._cameras = [_GigeCamera(aravis, "left", left_id, options)]
        try:
            self._cameras.append(_GigeCamera(aravis, "right", right_id, options))
        except SourceError:
            self._cameras[0].close()
            raise
        _x, _y, width, height = self._cameras[0].camera.get_region()
        self.image_size = (int(width), int(height))

    def _read(
        self, timeout_s: float
    ) -> tuple[float, float, np.ndarray, np.ndarray, tuple[int, int] | None]:
        left_cam, right_cam = self._cameras
        deadline = time.monotonic() + timeout_s
        if self.trigger == "software":
            left_cam.trigger()
            right_cam.trigger()
        t_left, left = left_cam.pop(timeout_s)
        t_right, right = right_cam.pop(max(deadline - time.monotonic(), 1e-3))
        while abs(t_right - t_left) > self.max_skew_s:  # re-pair: drop the older image
            self.dropped += 1
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise SourceError(f"{self.url}: no pair within {self.max_skew_s * 1e3:g} ms skew")
            if t_left < t_right:
                t_left, left = left_cam.pop(remaining)
            else:
                t_right, right = right_cam.pop(remaining)
        return t_left, t_right, left, right, None

    def _close(self) -> None:
        for camera in self._cameras:
            camera.close()


def _device_id(aravis: Any, target: str) -> str:
    if not target.isdigit():
        return target
    aravis.update_device_list()
    count = aravis.get_n_devices()
    if int(target) >= count:
        raise SourceError(f"aravis: no GigE camera {target} ({count} found)")
    device_id: str = aravis.get_device_id(int(target))
    return device_id


def open_url(url: SourceUrl, **kwargs: Any) -> AravisSource:
    """``aravis://LEFT,RIGHT?...`` -> ``AravisSource``; ``SourceError`` if Aravis is missing."""
    left, right, options = _parse(url)
    options.update(kwargs)
    aravis = _aravis()
    return AravisSource(_device_id(aravis, left), _device_id(aravis, right), url=url.url, **options)


def check_url(url: SourceUrl) -> None:
    """Raise ``ValueError`` if ``open_url`` would refuse ``url`` as malformed; opens nothing."""
    _parse(url)


def _parse(url: SourceUrl) -> tuple[str, str, dict[str, Any]]:
    url.check_options(OPTIONS)
    left, right = url.split_targets(2, what="Aravis device ids or indices")
    exposure = url.get_float("exposure_us", -1.0)
    gain = url.get_float("gain_db", float("-inf"))
    camera_fps = url.get_float("camera_fps", 0.0, minimum=0.0)
    options: dict[str, Any] = {
        "trigger": url.get_choice("trigger", TRIGGERS, "software"),
        "pixel_format": url.get_str("pixel_format"),
        "exposure_us": exposure if exposure >= 0 else None,
        "gain_db": gain if gain != float("-inf") else None,
        "camera_fps": camera_fps or None,
        "max_skew_ms": url.get_float("max_skew_ms", 5.0, minimum=0.0),
        "buffers": url.get_int("buffers", 4, minimum=1),
        "fps": url.get_float("fps", 0.0, minimum=0.0),
        "timeout_s": url.get_float("timeout", DEFAULT_TIMEOUT_S, minimum=1e-3),
    }
    return left, right, options
