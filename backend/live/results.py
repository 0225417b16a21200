"""What the live pipeline publishes: one frozen result per processed pair, and its status."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from backend.live.calibration import LiveCalibration
from backend.live.cloud import Cloud
from backend.live.colour import DisparityScale
from backend.stereo.disparity import DisparitySearch

STATES = ("starting", "running", "waiting", "error", "stopped")

JPEG_QUALITY = 85


@dataclass(frozen=True, eq=False)
class LiveResult:
    """One processed pair.

    Attributes:
        index: 1, 2, 3, ... per pipeline, one per published result (``wait_result(after=)``).
        seq: the pair's ``seq`` from the source.
        t_left: capture time of the left image, seconds (``time.time()`` clock).
        t_right: capture time of the right image, seconds.
        skew_ms: ``t_left - t_right``, milliseconds (positive: the left image was taken later).
        verge_steps: (left, right) stepper positions of the pair, or None.
        calibration: the calibration used and how it was chosen.
        left: (h, w, 3) BGR or (h, w) grey uint8 left image shown: rectified (and enhanced) when
            a calibration was used, else the raw image.
        right: the right image, likewise.
        rectified: whether ``left`` and ``right`` are rectified.
        disparity: (h, w) float32 rectified disparity of the left image, pixels, NaN invalid;
            None without a calibration.
        disparity_bgr: (h, w, 3) uint8 BGR colourised disparity (black: invalid), or None.
        scale: the colours' meaning, pixels and metres, or None.
        search: the disparity interval searched, or None.
        focal_px: rectified focal length, pixels (0 without a calibration).
        baseline_m: rectified baseline, metres (0 without a calibration).
        cloud: the point cloud (left camera frame), or None when off or without a calibration.
        stages_ms: (stage name, milliseconds) in the order run.
        total_ms: from taking the pair to publishing it, milliseconds.
        fps: processed pairs per second over the recent ones.
        dropped: pairs the source delivered that were never processed, since the start.
        warnings: one line each (calibration choice, narrowed search, stage errors).
        error: the error that stopped a stage on this pair, or None.
    """

    index: int
    seq: int
    t_left: float
    t_right: float
    skew_ms: float
    verge_steps: tuple[int, int] | None
    calibration: LiveCalibration
    left: np.ndarray
    right: np.ndarray
    rectified: bool
    disparity: np.ndarray | None
    disparity_bgr: np.ndarray | None
    scale: DisparityScale | None
    search: DisparitySearch | None
    focal_px: float
    baseline_m: float
    cloud: Cloud | None
    stages_ms: tuple[tuple[str, float], ...]
    total_ms: float
    fps: float
    dropped: int
    warnings: tuple[str, ...]
    error: str | None = None

    def jpeg(self, image: str, *, quality: int = JPEG_QUALITY) -> bytes | None:
        """``"left"``, ``"right"`` or ``"disparity"`` (colourised) as JPEG bytes; None if absent.

        Raises:
            ValueError: another image name.
        """
        images = {"left": self.left, "right": self.right, "disparity": self.disparity_bgr}
        if image not in images:
            raise ValueError(f"image must be one of {', '.join(images)}, got {image!r}")
        array = images[image]
        if array is None:
            return None
        ok, data = cv2.imencode(".jpg", array, [cv2.IMWRITE_JPEG_QUALITY, quality])
        return data.tobytes() if ok else None

    @property
    def stage_ms(self) -> dict[str, float]:
        """Milliseconds per stage (a fresh dict)."""
        return dict(self.stages_ms)

    def stats(self) -> dict[str, Any]:
        """The JSON object of the figures (no images): for the WebSocket and the status."""
        return {
            "index": self.index,
            "seq": self.seq,
            "t_left": self.t_left,
            "t_right": self.t_right,
            "skew_ms": self.skew_ms,
            "verge_steps": None if self.verge_steps is None else list(self.verge_steps),
            "rectified": self.rectified,
            "calibration": self.calibration.as_dict(),
            "search": None
            if self.search is None
            else {"min_px": self.search.min_disparity, "num": self.search.num_disparities},
            "scale": None if self.scale is None else self.scale.as_dict(),
            "cloud_points": None if self.cloud is None else len(self.cloud.points_m),
            "stage_ms": self.stage_ms,
            "total_ms": self.total_ms,
            "fps": self.fps,
            "dropped": self.dropped,
            "warnings": list(self.warnings),
            "error": self.error,
        }


@dataclass(frozen=True)
class LiveStatus:
    """The pipeline's health, for ``GET /api/live/status`` and the dashboard.

    Attributes:
        state: one of ``STATES``: "waiting" (no new pair from the source), "error" (the source
            raised, gave garbage, or a stage failed on the last pair).
        detail: what is going on, one line.
        processed: pairs processed since the start.
        dropped: pairs delivered by the source and never processed.
        garbage: pairs refused as garbage (wrong type, shape or dtype; by the cameras: a size
            change, left and right of different shapes, a blank image).
        source_errors: times the source raised (or the cameras failed: raised, ended, could not
            be opened).
        fps: processed pairs per second over the recent ones.
        last: the figures of the last result (``LiveResult.stats``), or None.
    """

    state: str
    detail: str
    processed: int
    dropped: int
    garbage: int
    source_errors: int
    fps: float
    last: dict[str, Any] | None

    def as_dict(self) -> dict[str, Any]:
        """The JSON object of the status."""
        return {
            "state": self.state,
            "detail": self.detail,
            "processed": self.processed,
            "dropped": self.dropped,
            "garbage": self.garbage,
            "source_errors": self.source_errors,
            "fps": self.fps,
            "last": self.last,
        }
