"""What the live routes do besides reading the status: change the settings, measure a pixel.

- ``change_settings``: a partial change (``{"matcher": {"algorithm": "bm"}}``) merged into the
  current ``LiveSettings`` and validated as a whole (types strictly, as JSON has them, then each
  section's own checks), so a bad value changes nothing and is reported with its field.
- ``measure_latest``: the range at a pixel of the left image of the newest camera pair (raw, or
  rectified: the frame of the live view's images and disparity), with the calibration the
  pipeline uses, by ``backend.stereo.measure.measure_pixel`` (the code of ``vergecal measure``).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Iterator
from typing import Any

from pydantic import BaseModel, TypeAdapter, ValidationError

from backend.live.calibration import LiveCalibration
from backend.live.pipeline import LivePipeline
from backend.live.rectify_stage import scaled_model
from backend.live.settings import SECTIONS, LiveSettings
from backend.rig.schemas import CalibrationPublic
from backend.stereo.measure import DEFAULT_WINDOW, Frame, Measurement, measure_pixel

_SETTINGS = TypeAdapter(LiveSettings)

C_INT_MAX = 2**31 - 1
"""Largest integer setting taken (the matchers' parameters are C ints)."""


class SettingsChangeError(ValueError):
    """A settings change that was refused; ``errors`` as FastAPI's 422 lists them.

    Args:
        errors: ``{"loc": [...], "msg": ..., "type": ...}`` each, ``loc`` from the body's root.
    """

    def __init__(self, errors: list[dict[str, Any]]) -> None:
        super().__init__("; ".join(str(e["msg"]) for e in errors))
        self.errors = errors


def change_settings(pipeline: LivePipeline, change: dict[str, Any]) -> LiveSettings:
    """Apply a partial settings change to ``pipeline``; the next pair uses the new settings.

    Args:
        pipeline: the running pipeline.
        change: top-level fields of ``LiveSettings``; a section (``matcher``, ``enhance``,
            ``cloud``) as an object of the fields to change.

    Returns:
        The settings now in force.

    Raises:
        SettingsChangeError: unknown fields, wrong types, non-finite numbers, integers beyond
            a C int, or values a section's checks refuse; nothing changes.
    """
    current = pipeline.settings.get()
    merged = current.as_dict()
    errors = [*_unknown_fields(change, merged), *_bad_numbers(change, [])]
    if errors:
        raise SettingsChangeError(errors)
    for name, value in change.items():
        if name in SECTIONS and isinstance(value, dict):
            merged[name].update(value)
        else:
            merged[name] = value
    try:
        new = _SETTINGS.validate_json(json.dumps(merged), strict=True)
    except ValidationError as exc:
        raise SettingsChangeError(
            [
                {
                    "loc": list(e["loc"]),
                    "msg": e["msg"].removeprefix("Value error, "),
                    "type": e["type"],
                }
                for e in exc.errors(include_url=False)
            ]
        ) from None
    fields = {f.name: getattr(new, f.name) for f in dataclasses.fields(LiveSettings)}
    return pipeline.update_settings(**fields)


def _unknown_fields(change: dict[str, Any], known: dict[str, Any]) -> Iterator[dict[str, Any]]:
    for name, value in change.items():
        if name not in known:
            yield {
                "loc": [name],
                "msg": f"unknown live setting {name!r}",
                "type": "extra_forbidden",
            }
        elif name in SECTIONS and isinstance(value, dict):
            for field in value:
                if field not in known[name]:
                    yield {
                        "loc": [name, field],
                        "msg": f"unknown {name} setting {field!r}",
                        "type": "extra_forbidden",
                    }


def _bad_numbers(value: Any, loc: list[str | int]) -> Iterator[dict[str, Any]]:
    """Non-finite floats, and integers OpenCV's matchers cannot take (a C int)."""
    if isinstance(value, float) and not math.isfinite(value):
        yield {"loc": loc, "msg": "must be a finite number", "type": "finite_number"}
    elif isinstance(value, int) and not isinstance(value, bool) and abs(value) > C_INT_MAX:
        yield {"loc": loc, "msg": f"must be within +-{C_INT_MAX}", "type": "int_range"}
    elif isinstance(value, dict):
        for key, item in value.items():
            yield from _bad_numbers(item, [*loc, key])
    elif isinstance(value, list):
        for i, item in enumerate(value):
            yield from _bad_numbers(item, [*loc, i])


class NotReadyError(RuntimeError):
    """Nothing to measure yet: no camera pair, or no processed result (HTTP 503)."""


class NoCalibrationError(RuntimeError):
    """The pipeline has no usable calibration for the newest pair (HTTP 409)."""


class MeasurementPublic(BaseModel):
    """The range at a pixel of the left image (``vergecal measure --json`` plus provenance).

    ``pixel`` is the raw left image's, ``rectified_pixel`` the rectified one's (``frame`` says
    which one was asked for; the other is where it maps). Lengths in metres, in the left camera
    frame; ``*_sigma_*`` are 1-sigma uncertainties (the window's disparity spread and a 0.25 px
    matching floor); ``low_support``: fewer than half the window's pixels have a disparity (an
    edge, occlusion, no texture): doubt the range.
    """

    frame: Frame
    pixel: list[float]
    rectified_pixel: list[float]
    disparity_px: float
    z_m: float
    range_m: float
    point_m: list[float]
    valid_count: int
    valid_fraction: float
    low_support: bool
    window: int
    disparity_sigma_px: float
    z_sigma_m: float
    range_sigma_m: float
    min_disparity: int
    num_disparities: int
    seq: int
    t_left: float
    verge_steps: list[int] | None
    range_limits_m: list[float]
    calibration: CalibrationPublic


def measure_latest(
    pipeline: LivePipeline,
    pair: Any,
    x: float,
    y: float,
    *,
    window: int = DEFAULT_WINDOW,
    frame: Frame = "raw",
) -> MeasurementPublic:
    """Measure pixel (x, y) of the left image of ``pair`` with the pipeline's calibration.

    Args:
        pipeline: the running pipeline (its newest result says which calibration is in use;
            its matcher settings give the working range and the SGBM settings).
        pair: the newest ``FramePair`` of the cameras (raw images), or None.
        x: column of the left image, pixels.
        y: row of the left image, pixels.
        window: side of the window of disparities, odd.
        frame: ``"raw"``: (x, y) of the raw left image; ``"rectified"``: of the rectified left
            image the pipeline shows (the model scaled to the frames, as the pipeline scales it).

    Raises:
        NotReadyError: no pair, or no processed result yet.
        NoCalibrationError: the pipeline uses none, or the rig has moved since its newest result.
        MeasurementError: the pixel cannot be measured (outside, no disparity, bad window).
    """
    result = pipeline.latest()
    if pair is None or result is None:
        raise NotReadyError("no frame yet: the camera has delivered no pair the pipeline processed")
    calibration: LiveCalibration = result.calibration
    if calibration.model is None:
        reason = "; ".join(calibration.warnings) or "none"
        raise NoCalibrationError(f"no calibration in use ({reason})")
    steps = None if pair.verge_steps is None else tuple(int(s) for s in pair.verge_steps)
    if steps != result.verge_steps:
        raise NoCalibrationError(
            f"the rig moved (steps {result.verge_steps} -> {steps}) since the newest processed "
            "pair: its calibration may not hold; try again"
        )
    height, width = pair.left.shape[:2]
    try:
        model = scaled_model(calibration.model, (width, height))
    except ValueError as exc:
        raise NoCalibrationError(str(exc)) from None
    matcher = pipeline.settings.get().matcher
    measurement: Measurement = measure_pixel(
        model,
        pair.left,
        pair.right,
        x,
        y,
        window=window,
        range_m=matcher.range_m,
        settings=matcher.sgbm(),
        frame=frame,
    )
    return MeasurementPublic.model_validate(
        {
            "frame": frame,
            **measurement.to_dict(),
            "seq": int(pair.seq),
            "t_left": float(pair.t_left),
            "verge_steps": None if steps is None else list(steps),
            "range_limits_m": list(matcher.range_m),
            "calibration": calibration.as_dict(),
        }
    )
