"""Request and response models of the rig control routes (``/api/rig``; angles in degrees).

Requests refuse unknown fields and out-of-range numbers with a 422 naming the field (steps are
JSON integers: ``"1"``, ``true`` or ``1.0`` are refused, not read as one step): an axis
other than ``L``/``R``, a relative move beyond the widest soft range (``2 * LIMIT_BOUND`` = 128
steps), an absolute position or a limit beyond ``LIMIT_BOUND`` (64), a wait beyond 30 s, a
non-positive or non-finite distance.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from backend.rig.service import MAX_WAIT_S
from hw.protocol import spec

Axis = Literal["L", "R"]
MAX_POSITION = spec.LIMIT_BOUND
"""Largest |absolute position| or |limit|, steps (PROTOCOL.md: limits within +-64)."""
MAX_MOVE = 2 * spec.LIMIT_BOUND
"""Largest |relative move|, steps: from one end of the widest soft range to the other."""
MAX_DISTANCE_M = 1000.0
MAX_TABLE_ROWS = 1000


class _Request(BaseModel):
    model_config = ConfigDict(extra="forbid")

    wait_s: float = Field(
        0.0,
        ge=0.0,
        le=MAX_WAIT_S,
        strict=True,
        description="wait up to this long for the motors to reach their targets, seconds",
    )


class MoveRequest(_Request):
    """Move one axis by ``steps`` relative to its current target."""

    axis: Axis = Field(description="L (left camera) or R (right camera)")
    steps: int = Field(ge=-MAX_MOVE, le=MAX_MOVE, strict=True, description="+ outward, - inward")


class GotoRequest(_Request):
    """Move one axis to an absolute position."""

    axis: Axis = Field(description="L (left camera) or R (right camera)")
    position: int = Field(ge=-MAX_POSITION, le=MAX_POSITION, strict=True, description="steps")


class VergeRequest(_Request):
    """Add ``steps`` to both axes: negative converges, positive diverges."""

    steps: int = Field(ge=-MAX_MOVE, le=MAX_MOVE, strict=True)


class HomeRequest(_Request):
    """Move both axes to 0."""


class LimitsRequest(BaseModel):
    """Soft limits of one axis: ``min_steps <= 0 <= max_steps``, within +-64."""

    model_config = ConfigDict(extra="forbid")

    axis: Axis = Field(description="L (left camera) or R (right camera)")
    min_steps: int = Field(ge=-MAX_POSITION, le=0, strict=True)
    max_steps: int = Field(ge=0, le=MAX_POSITION, strict=True)


class ErrorRowIn(BaseModel):
    """One measured range error (``backend.stereo.sensitivity``'s table row)."""

    model_config = ConfigDict(extra="forbid")

    verge_steps: int = Field(ge=-MAX_MOVE, le=MAX_MOVE, strict=True)
    distance_m: float = Field(gt=0.0, le=MAX_DISTANCE_M, allow_inf_nan=False, strict=True)
    range_error_percent: float = Field(allow_inf_nan=False, ge=-1000.0, le=1000.0, strict=True)


class AutoVergeRequest(_Request):
    """Verge for a target distance; ``table``: measured range errors (default: the store's)."""

    distance_m: float = Field(gt=0.0, le=MAX_DISTANCE_M, allow_inf_nan=False, strict=True)
    table: list[ErrorRowIn] | None = Field(None, max_length=MAX_TABLE_ROWS)


class StepsPublic(BaseModel):
    """(left, right) logical steps."""

    L: int
    R: int


class DegreesPublic(BaseModel):
    """(left, right) degrees."""

    L: float
    R: float


class LimitsPublic(BaseModel):
    """Soft limits [min, max] of each axis, steps."""

    L: tuple[int, int]
    R: tuple[int, int]


class AnglesPublic(BaseModel):
    """Commanded (steps x deg_per_step) and estimated (the calibration's) angles, degrees.

    ``commanded_convergence_deg`` = -(L + R) x deg_per_step, the commanded angle between the
    optical axes (+ converged); ``estimated_convergence_deg`` = the yaw of the calibration's
    ``R_right_left`` at this position (None without one): the loose mount makes them differ.
    """

    deg_per_step: float
    commanded_deg: DegreesPublic
    target_deg: DegreesPublic
    commanded_convergence_deg: float
    estimated_convergence_deg: float | None
    estimate_source: str | None


class CalibrationPublic(BaseModel):
    """The calibration the live pipeline uses at a position (``backend.live.calibration``)."""

    how: str
    version_ids: list[int]
    verge_steps: int | None
    key: str
    medium: str | None
    warnings: list[str]


class RigStatePublic(BaseModel):
    """The steppers now: positions, targets, state, limits, angles, calibration in use."""

    connected: bool
    controller: str
    positions: StepsPublic
    targets: StepsPublic
    state: str
    limits: LimitsPublic | None
    verge_steps: int | None
    angles: AnglesPublic
    calibration: CalibrationPublic


class CommandPublic(BaseModel):
    """A command the controller accepted, and the steppers after it."""

    action: str
    targets: StepsPublic
    arrived: bool | None
    elapsed_s: float
    state: RigStatePublic


class CandidatePublic(BaseModel):
    """A verge position auto-verge considered, and what calibrates it."""

    verge_steps: int
    source: str
    version_id: int


class RefusedPublic(BaseModel):
    """A position auto-verge left out, and why."""

    verge_steps: int
    reason: str


class AutoVergePublic(BaseModel):
    """Where auto-verge moved, why, and the calibration the pipeline uses there.

    ``best``/``runner_up`` are ``recommend_verge``'s estimates (position, expected signed error,
    the table rows used); ``not_active`` lists approved versions made at the position that lab
    staff have not activated (nothing is activated by auto-verge).
    """

    distance_m: float
    medium: str
    verge_steps: int
    expected_error_percent: float
    best: dict[str, object]
    runner_up: dict[str, object] | None
    figures: Literal["store", "request"]
    candidates: list[CandidatePublic]
    refused: list[RefusedPublic]
    calibration: CalibrationPublic
    not_active: list[int]
    notes: list[str]
    command: CommandPublic
