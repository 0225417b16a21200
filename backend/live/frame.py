"""The stages of one frame, in order and timed: rectify, enhance, match, colour, restore, cloud.

``FrameProcessor.process`` takes a checked pair, the calibration and a settings snapshot and
returns the images, maps and cloud with the milliseconds of each stage. It keeps what outlives a
frame: the rectification cache and the previous frame's range map (for the attenuation
restoration in "previous" mode). A stage that fails (a calibration of another aspect ratio, a
search range that does not fit) leaves the raw images and names the error; it never raises.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from backend.live.calibration import LiveCalibration
from backend.live.cloud import Cloud, point_cloud
from backend.live.cloud_worker import CloudError
from backend.live.colour import DisparityScale, colourise, disparity_scale
from backend.live.enhance import enhance, range_map, restore_attenuation
from backend.live.match import match, search_range
from backend.live.messages import message_of
from backend.live.rectify_stage import RectifyCache
from backend.live.settings import LiveSettings
from backend.stereo.disparity import DisparitySearch
from backend.stereo.rectify import rectify_pair

log = logging.getLogger(__name__)


@dataclass
class Frame:
    """The outputs of the stages for one pair (filled in as they run).

    Attributes:
        left: the left image shown (raw, or rectified and enhanced).
        right: the right image shown.
        rectified: whether ``left``/``right`` are rectified.
        disparity: (h, w) float32 disparity, pixels, NaN invalid, or None.
        disparity_bgr: (h, w, 3) uint8 colourised disparity, or None.
        scale: the colour scale, or None.
        search: the interval searched, or None.
        focal_px: rectified focal length, pixels.
        baseline_m: rectified baseline, metres.
        cloud: the point cloud, or None.
        stages_ms: (stage, milliseconds) in order.
        warnings: one line each.
        error: what stopped the stages, or None.
    """

    left: np.ndarray
    right: np.ndarray
    rectified: bool = False
    disparity: np.ndarray | None = None
    disparity_bgr: np.ndarray | None = None
    scale: DisparityScale | None = None
    search: DisparitySearch | None = None
    focal_px: float = 0.0
    baseline_m: float = 0.0
    cloud: Cloud | None = None
    stages_ms: list[tuple[str, float]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    error: str | None = None


class _Timer:
    """Times one stage into ``frame.stages_ms``."""

    def __init__(self, frame: Frame, name: str) -> None:
        self.frame, self.name = frame, name

    def __enter__(self) -> None:
        self.t0 = time.perf_counter()

    def __exit__(self, *exc: object) -> None:
        self.frame.stages_ms.append((self.name, 1000.0 * (time.perf_counter() - self.t0)))


class FrameProcessor:
    """Runs the stages; holds the rectification cache and the previous range map."""

    def __init__(self) -> None:
        self.rectify_cache = RectifyCache()
        self._previous_range: np.ndarray | None = None

    def process(
        self,
        left: np.ndarray,
        right: np.ndarray,
        calibration: LiveCalibration,
        settings: LiveSettings,
    ) -> Frame:
        """Run every stage on a raw pair (checked: uint8, same shape).

        Args:
            left: (h, w, 3) BGR or (h, w) grey uint8 raw left image.
            right: the raw right image, same shape.
            calibration: the calibration to use (``model`` None: raw images only).
            settings: the settings snapshot for this pair.
        """
        frame = Frame(left=left, right=right)
        if calibration.model is None:
            return frame
        try:
            self._stages(frame, calibration, settings)
        except (ValueError, cv2.error) as exc:
            frame.error = message_of(exc)
            frame.warnings.append(frame.error)
        return frame

    def _stages(self, frame: Frame, calibration: LiveCalibration, settings: LiveSettings) -> None:
        assert calibration.model is not None
        h, w = frame.left.shape[:2]
        with _Timer(frame, "rectify"):
            model, rect = self.rectify_cache.get(calibration.key, calibration.model, (w, h))
            left, right = rectify_pair(model, frame.left, frame.right)
        frame.left, frame.right, frame.rectified = left, right, True
        frame.focal_px, frame.baseline_m = rect.focal_px, rect.baseline_m
        options = settings.enhance
        attenuation = options.attenuation_per_m > 0
        if (
            options.contrast_mask
            or options.clahe
            or (attenuation and options.attenuation_range == "previous")
        ):
            with _Timer(frame, "enhance"):
                left, right = enhance(left, options), enhance(right, options)
                previous = self._previous_range
                if attenuation and options.attenuation_range == "previous" and previous is not None:
                    if previous.shape == left.shape[:2]:
                        left = restore_attenuation(left, previous, options.attenuation_per_m)
                        right = restore_attenuation(right, previous, options.attenuation_per_m)
            frame.left, frame.right = left, right
        with _Timer(frame, "disparity"):
            search, narrowed = search_range(rect.focal_px, rect.baseline_m, w, settings.matcher)
            frame.warnings.extend(narrowed)
            disparity = match(left, right, search, settings.matcher)
        frame.disparity, frame.search = disparity, search
        with _Timer(frame, "colour"):
            scale = disparity_scale(search, focal_px=rect.focal_px, baseline_m=rect.baseline_m)
            frame.disparity_bgr, frame.scale = colourise(disparity, scale), scale
        if attenuation:
            with _Timer(frame, "range"):
                ranges = range_map(
                    disparity,
                    focal_px=rect.focal_px,
                    baseline_m=rect.baseline_m,
                    cx=float(rect.P1[0, 2]),
                    cy=float(rect.P1[1, 2]),
                )
                if options.attenuation_range == "current":
                    frame.left = restore_attenuation(left, ranges, options.attenuation_per_m)
                    frame.right = restore_attenuation(right, ranges, options.attenuation_per_m)
            self._previous_range = ranges
        else:
            self._previous_range = None
        if settings.cloud.enabled:
            with _Timer(frame, "cloud"):
                try:
                    frame.cloud = point_cloud(model, disparity, frame.left, settings.cloud)
                except CloudError as exc:  # the images and disparity stand without it
                    frame.warnings.append(str(exc))
