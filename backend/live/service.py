"""The live pipeline as the service runs it: on the runtime's newest pair, with the store's
calibration for the configured rig and medium."""

from __future__ import annotations

from backend.config import Settings
from backend.live.calibration import store_loader
from backend.live.pipeline import LivePipeline
from backend.live.settings import LiveSettings, MatcherSettings
from backend.runtime import RigRuntime
from calib_store.db import Store


def start_pipeline(settings: Settings, store: Store, runtime: RigRuntime) -> LivePipeline | None:
    """Start the pipeline of ``settings`` (None when ``settings.live`` is off)."""
    if not settings.live:
        return None
    pipeline = LivePipeline(
        runtime.latest_pair,
        store_loader(store, settings.rig, settings.medium),
        settings=LiveSettings(matcher=MatcherSettings(range_m=settings.live_range_m)),
        faults=runtime.camera_faults,
    )
    pipeline.start()
    return pipeline
