"""Bringing decoded images to the ``FramePair`` form: (H, W, 3) uint8 BGR or (H, W) uint8 grey."""

from __future__ import annotations

import cv2
import numpy as np


def to_frame(image: np.ndarray) -> np.ndarray:
    """Convert a decoded image to uint8 BGR or grey.

    (H, W, 1) becomes (H, W); BGRA drops its alpha; 16-bit images keep their 8 high bits.

    Args:
        image: (H, W), (H, W, 1), (H, W, 3) or (H, W, 4); uint8 or uint16.

    Returns:
        (H, W) or (H, W, 3) uint8, C-contiguous.

    Raises:
        ValueError: another dtype or number of channels.
    """
    if image.dtype == np.uint16:
        image = (image >> 8).astype(np.uint8)
    if image.dtype != np.uint8:
        raise ValueError(f"unsupported pixel type {image.dtype} (expected 8 or 16 bit)")
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    elif image.ndim == 3 and image.shape[2] == 4:
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] != 3) or image.size == 0:
        raise ValueError(f"unsupported image shape {image.shape}")
    return np.ascontiguousarray(image)


def read_image(path: str) -> np.ndarray:
    """Decode an image file as stored (grey stays grey) and bring it to the ``FramePair`` form.

    Raises:
        ValueError: the file is missing, unreadable, corrupt or of an unsupported type.
    """
    try:
        with open(path, "rb") as stream:
            data = np.frombuffer(stream.read(), dtype=np.uint8)
    except OSError as exc:
        raise ValueError(f"cannot read {path}: {exc.strerror or exc}") from None
    try:
        image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    except cv2.error as exc:
        raise ValueError(f"cannot decode {path}: {exc}") from None
    if image is None:
        raise ValueError(f"cannot decode {path}: not an image or corrupt")
    try:
        return to_frame(image)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


def image_size_of(path: str) -> tuple[int, int]:
    """(w, h) of an image file (decodes it); ``ValueError`` as ``read_image``."""
    image = read_image(path)
    return (image.shape[1], image.shape[0])
