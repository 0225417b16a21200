"""Colourised disparity (BGR, ready for JPEG) and its scale in pixels and metres."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from backend.stereo.disparity import DisparitySearch

COLORMAP = cv2.COLORMAP_TURBO
TICKS = 5


@dataclass(frozen=True)
class DisparityScale:
    """What the colours of a colourised disparity mean.

    Attributes:
        min_px: disparity of the first colour (blue, far), pixels.
        max_px: disparity of the last colour (red, near), pixels.
        colormap: the OpenCV colour map's name.
        ticks: (disparity px, depth Z = f B / d metres or None, position 0..1 along the bar).
    """

    min_px: float
    max_px: float
    colormap: str
    ticks: tuple[tuple[float, float | None, float], ...]

    def as_dict(self) -> dict[str, object]:
        """The JSON object of the scale."""
        return {
            "min_px": self.min_px,
            "max_px": self.max_px,
            "colormap": self.colormap,
            "ticks": [{"disparity_px": d, "z_m": z, "position": p} for d, z, p in self.ticks],
        }


def disparity_scale(
    search: DisparitySearch, *, focal_px: float, baseline_m: float
) -> DisparityScale:
    """The scale of ``colourise`` over ``search`` (depth of each tick for this calibration)."""
    low, high = float(search.min_disparity), float(search.max_disparity)
    ticks = []
    for d in np.linspace(low, high, TICKS):
        z = float(focal_px * baseline_m / d) if d > 0 else None
        ticks.append((float(d), z, float((d - low) / (high - low)) if high > low else 0.0))
    return DisparityScale(low, high, "turbo", tuple(ticks))


def colourise(disparity: np.ndarray, scale: DisparityScale) -> np.ndarray:
    """(h, w, 3) uint8 BGR of a (h, w) float32 disparity map; black where it is NaN."""
    span = max(scale.max_px - scale.min_px, 1e-6)
    valid = np.isfinite(disparity)
    level = (disparity - np.float32(scale.min_px)) * np.float32(255.0 / span)
    np.copyto(level, 0.0, where=~valid)
    np.rint(level, out=level)
    np.clip(level, 0, 255, out=level)
    out = cv2.applyColorMap(level.astype(np.uint8), COLORMAP)
    np.multiply(out, valid[:, :, None], out=out)
    return out
