"""Enhancement of rectified images: contrast mask, CLAHE, attenuation restoration.

- Contrast mask on the CIELAB lightness: ``L' = 1.5 L - 0.5 median(L)`` (clipped to the 8-bit
  range; OpenCV's 8-bit L is ``255 / 100`` of CIELAB's, and the formula is linear, so it holds on
  either scale).
- CLAHE of L (of the image itself when it is grey).
- Attenuation restoration ``I_r = I exp(c r)``: light that travelled ``r`` metres from the object
  to the camera lost ``exp(-c r)``; ``r`` comes from the stereo range per pixel (where the range is
  unknown, the median of the known ranges), ``c`` is chosen by the operator.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np

from backend.live.settings import EnhanceSettings

CONTRAST_GAIN = 1.5
CONTRAST_OFFSET = 0.5


def _with_lightness(image: np.ndarray, change: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """Apply ``change`` (uint8 (h, w) -> uint8 (h, w)) to L of a BGR image, or to a grey image."""
    if image.ndim == 2:
        return np.asarray(change(image), dtype=np.uint8)
    lab = cv2.cvtColor(image, cv2.COLOR_BGR2LAB)
    lab[:, :, 0] = change(lab[:, :, 0])
    return cv2.cvtColor(lab, cv2.COLOR_LAB2BGR)


def contrast_mask_lightness(lightness: np.ndarray) -> np.ndarray:
    """``1.5 L - 0.5 median(L)`` of an (h, w) uint8 lightness, rounded and clipped to uint8."""
    median = float(np.median(lightness))
    out = CONTRAST_GAIN * lightness.astype(np.float32) - CONTRAST_OFFSET * median
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def contrast_mask(image: np.ndarray) -> np.ndarray:
    """The contrast mask of an (h, w, 3) BGR or (h, w) grey uint8 image (same shape)."""
    return _with_lightness(image, contrast_mask_lightness)


def clahe(image: np.ndarray, *, clip: float = 2.0, tiles: int = 8) -> np.ndarray:
    """CLAHE of L of an (h, w, 3) BGR image, or of an (h, w) grey one (uint8, same shape)."""
    equaliser = cv2.createCLAHE(clipLimit=clip, tileGridSize=(tiles, tiles))
    return _with_lightness(image, equaliser.apply)


def restore_attenuation(image: np.ndarray, range_m: np.ndarray, c_per_m: float) -> np.ndarray:
    """``I exp(c r)`` per pixel, clipped to uint8.

    Args:
        image: (h, w, 3) or (h, w) uint8.
        range_m: (h, w) range of each pixel's scene point from the camera, metres; NaN where
            unknown (the median of the finite ranges is used there; all unknown: no change).
        c_per_m: attenuation coefficient, 1/metre.

    Returns:
        The restored image, same shape and dtype.
    """
    if range_m.shape != image.shape[:2]:
        raise ValueError(f"range map {range_m.shape} does not match the image {image.shape[:2]}")
    finite = np.isfinite(range_m)
    if not finite.any() or c_per_m == 0.0:
        return image.copy()
    r = np.where(finite, range_m, float(np.median(range_m[finite]))).astype(np.float32)
    gain = np.exp(np.float32(c_per_m) * r)
    if image.ndim == 3:
        gain = gain[:, :, None]
    return np.clip(np.rint(image.astype(np.float32) * gain), 0, 255).astype(np.uint8)


def enhance(image: np.ndarray, settings: EnhanceSettings) -> np.ndarray:
    """Contrast mask then CLAHE, as ``settings`` asks (the order the studies used)."""
    if settings.contrast_mask:
        image = contrast_mask(image)
    if settings.clahe:
        image = clahe(image, clip=settings.clahe_clip, tiles=settings.clahe_tiles)
    return image


def range_map(
    disparity: np.ndarray, *, focal_px: float, baseline_m: float, cx: float, cy: float
) -> np.ndarray:
    """(h, w) float32 range of each rectified left pixel, metres, NaN without a disparity.

    ``Z = f B / d`` and the range along the pixel's ray, ``Z sqrt(1 + x'^2 + y'^2)``; a rotation
    (the rectification) keeps ranges, so this is the range from the left camera centre (exact
    for a pinhole model; for flat ports it ignores their millimetres of ray offset).
    """
    h, w = disparity.shape
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(disparity > 0, np.float32(focal_px * baseline_m) / disparity, np.nan)
    x = (np.arange(w, dtype=np.float32) - np.float32(cx)) / np.float32(focal_px)
    y = (np.arange(h, dtype=np.float32) - np.float32(cy)) / np.float32(focal_px)
    return np.asarray(z * np.sqrt(1.0 + x[None, :] ** 2 + y[:, None] ** 2), dtype=np.float32)
