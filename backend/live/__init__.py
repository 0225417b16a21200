"""The live stereo pipeline: calibration choice, stages, the pipeline thread (see docs/live.md)."""

from backend.live.calibration import (
    LiveCalibration,
    StoredDocument,
    choose_calibration,
    load_calibration,
    store_loader,
    verge_position,
)
from backend.live.pipeline import LivePipeline
from backend.live.results import LiveResult, LiveStatus
from backend.live.settings import (
    CloudSettings,
    EnhanceSettings,
    LiveSettings,
    MatcherSettings,
    SettingsBox,
)

__all__ = [
    "CloudSettings",
    "EnhanceSettings",
    "LiveCalibration",
    "LivePipeline",
    "LiveResult",
    "LiveSettings",
    "LiveStatus",
    "MatcherSettings",
    "SettingsBox",
    "StoredDocument",
    "choose_calibration",
    "load_calibration",
    "store_loader",
    "verge_position",
]
