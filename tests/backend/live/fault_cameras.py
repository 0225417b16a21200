"""``fault://NAME``: a stereo camera source that a test drives into faults and back.

Registered through ``hw.cameras``' URL scheme (``register_scheme("fault", __name__)``), so the
app opens it as it opens any camera: ``RigRuntime`` reads it through the real ``StereoSource``
(its numbering, pacing and image checks) and the live pipeline takes its pairs. Only the camera
itself is stood in for: ``PLANS[NAME].mode`` says what it does next.

Modes: ``good`` (a textured fronto-parallel pair), ``raise`` (unplugged: every read and every
open fails), ``end`` (the stream ended: reads end, opens fail until it comes back),
``wrong_size`` (twice the size), ``truncated`` (only the top half of each image arrived),
``mismatch`` (the right image is half as wide as the left) and ``zeros`` (all-zero images of the
right size: a camera delivering empty buffers).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hw.cameras.base import SourceClosed, SourceError, StereoSource
from hw.cameras.urls import SourceUrl
from tests.backend.live.helpers import shifted_pair

MODES = ("good", "raise", "end", "wrong_size", "truncated", "mismatch", "zeros")
SIZE = (160, 120)
"""(w, h) pixels of a good image."""


@dataclass
class FaultPlan:
    """What the camera named by a ``fault://`` URL does now, and what it was asked.

    Attributes:
        mode: one of ``MODES``.
        opens: times the source was opened (or tried to be).
        reads: pairs asked for.
    """

    mode: str = "good"
    opens: int = 0
    reads: int = 0
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def set(self, mode: str) -> None:
        """Switch to ``mode`` from the next read (or open) on."""
        assert mode in MODES, mode
        with self._lock:
            self.mode = mode


PLANS: dict[str, FaultPlan] = {}
"""Plans by the ``NAME`` of ``fault://NAME``."""


class FaultSource(StereoSource):
    """The source of one plan, paced to ``fps``."""

    def __init__(self, plan: FaultPlan, url: str, *, fps: float) -> None:
        super().__init__(url, fps=fps)
        self.plan = plan
        self.image_size = SIZE
        self._left, self._right = shifted_pair(*SIZE, 8)

    def _read(
        self, timeout_s: float
    ) -> tuple[float, float, np.ndarray, np.ndarray, tuple[int, int] | None]:
        with self.plan._lock:
            self.plan.reads += 1
            mode = self.plan.mode
        if mode == "raise":
            raise SourceError(f"{self.url}: camera unplugged (test fault)")
        if mode == "end":
            raise SourceClosed(f"{self.url}: the stream ended (test fault)")
        left, right = self._left, self._right
        height, width = left.shape[:2]
        if mode == "wrong_size":
            left, right = (np.tile(image, (2, 2, 1)) for image in (left, right))
        elif mode == "truncated":
            left, right = left[: height // 2], right[: height // 2]
        elif mode == "mismatch":
            right = right[:, : width // 2]
        elif mode == "zeros":
            left, right = np.zeros_like(left), np.zeros_like(right)
        now = time.time()
        return now, now, left.copy(), right.copy(), None


def open_url(url: SourceUrl, **kwargs: Any) -> FaultSource:
    """``fault://NAME?fps=F`` -> the source of ``PLANS[NAME]`` (SourceError while unplugged)."""
    url.check_options(("fps",))
    plan = PLANS[url.single_target(what="plan name")]
    with plan._lock:
        plan.opens += 1
        mode = plan.mode
    if mode in ("raise", "end"):
        raise SourceError(f"{url.url}: cannot open: no camera (test fault)")
    return FaultSource(plan, url.url, fps=url.get_float("fps", 10.0, minimum=0.0))
