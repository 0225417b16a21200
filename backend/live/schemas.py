"""The JSON models of the live pipeline's routes (OpenAPI), from ``LiveStatus``."""

from __future__ import annotations

from pydantic import BaseModel

from backend.live.results import LiveStatus
from backend.rig.schemas import CalibrationPublic


class SearchPublic(BaseModel):
    """The disparity interval searched, pixels."""

    min_px: int
    num: int


class ScaleTickPublic(BaseModel):
    """One tick of the colourised disparity's scale."""

    disparity_px: float
    z_m: float | None
    position: float


class ScalePublic(BaseModel):
    """What the colours of the disparity image mean (``turbo``: blue far, red near)."""

    min_px: float
    max_px: float
    colormap: str
    ticks: list[ScaleTickPublic]


class LastPairPublic(BaseModel):
    """The figures of the last processed pair (times in ms, ``skew_ms`` = t_left - t_right)."""

    index: int
    seq: int
    t_left: float
    t_right: float
    skew_ms: float
    verge_steps: list[int] | None
    rectified: bool
    calibration: CalibrationPublic
    search: SearchPublic | None
    scale: ScalePublic | None
    cloud_points: int | None
    stage_ms: dict[str, float]
    total_ms: float
    fps: float
    dropped: int
    warnings: list[str]
    error: str | None


class LiveStatusPublic(BaseModel):
    """The live pipeline: state, counts, frame rate and the last pair's figures."""

    state: str
    detail: str
    processed: int
    dropped: int
    garbage: int
    source_errors: int
    fps: float
    last: LastPairPublic | None

    @classmethod
    def of(cls, status: LiveStatus) -> LiveStatusPublic:
        """The model of a status."""
        return cls.model_validate(status.as_dict())
