"""The rig: telemetry and the latest frames, and rig control (moves, verge, stop, limits,
auto-verge: ``backend.rig``)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Response
from pydantic import BaseModel

from backend.api.deps import CurrentUser, OperatorUser, RigServiceDep, RuntimeDep, require_role
from backend.auth.identity import AuthUser
from backend.auth.roles import LAB, OPERATOR
from backend.rig.errors import RigError
from backend.rig.schemas import (
    AutoVergePublic,
    AutoVergeRequest,
    CommandPublic,
    GotoRequest,
    HomeRequest,
    LimitsRequest,
    MoveRequest,
    RigStatePublic,
    VergeRequest,
)
from backend.rig.service import CommandResult
from backend.stereo.sensitivity import ErrorRow
from hw.serial.telemetry import TelemetrySample

router = APIRouter(prefix="/api/rig", tags=["rig"])

StopUser = Annotated[AuthUser, require_role(OPERATOR, LAB)]
"""Who may stop the motors: every role but support (a stop is a safety action)."""
COMMAND_ERRORS: dict[int | str, dict[str, Any]] = {
    409: {"description": "the controller is in SHUTDOWN (or auto-verge: nothing to verge to)"},
    422: {"description": "invalid input, or a target outside the soft limits"},
    503: {"description": "the canister controller is not connected or does not answer"},
}
"""The refusals of the rig commands, for the OpenAPI document."""


class TelemetryPublic(BaseModel):
    """One telemetry sample of the canister (temperatures in C, humidity in %, supply in V)."""

    t_host_s: float
    cpu_c: float | None
    ssd_c: float | None
    bat_c: float | None
    air_c: float | None
    rh_pct: float | None
    supply_v: float | None
    steps: tuple[int, int]
    targets: tuple[int, int]
    state: str
    bad_lines: int


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def _public(sample: TelemetrySample) -> TelemetryPublic:
    return TelemetryPublic(
        t_host_s=sample.t_host_s,
        cpu_c=_finite(sample.cpu_c),
        ssd_c=_finite(sample.ssd_c),
        bat_c=_finite(sample.bat_c),
        air_c=_finite(sample.air_c),
        rh_pct=_finite(sample.rh_pct),
        supply_v=_finite(sample.supply_v),
        steps=sample.steps,
        targets=sample.targets,
        state=sample.state,
        bad_lines=sample.bad_lines,
    )


@router.get("/telemetry")
def telemetry(runtime: RuntimeDep, limit: int = 100) -> list[TelemetryPublic]:
    """The most recent telemetry samples, oldest first (at most ``limit``)."""
    samples = runtime.telemetry.samples() if runtime.telemetry is not None else []
    if not samples and (runtime.link is None or not runtime.link.connected):
        raise HTTPException(503, "the canister controller is not connected")
    return [_public(s) for s in samples[-max(limit, 1) :]]


@router.get(
    "/frames/{side}.jpg",
    response_class=Response,
    responses={200: {"content": {"image/jpeg": {}}}},
)
def frame(runtime: RuntimeDep, side: str) -> Response:
    """The newest ``left`` or ``right`` camera image as JPEG."""
    if side not in ("left", "right"):
        raise HTTPException(404, "side is left or right")
    data = runtime.latest_jpeg(side)
    if data is None:
        raise HTTPException(503, "no frame yet")
    return Response(data, media_type="image/jpeg", headers={"Cache-Control": "no-store"})


# --- rig control (backend/rig): operator and admin; stop also lab; support reads only ---


def _answer(call: Callable[[], CommandResult]) -> CommandPublic:
    try:
        return CommandPublic.model_validate(call().as_dict())
    except RigError as exc:
        raise HTTPException(exc.status_code, str(exc)) from None


@router.get("/state")
def state(service: RigServiceDep, user: CurrentUser) -> RigStatePublic:
    """Positions, targets, state, soft limits, angles (commanded and estimated), calibration."""
    return RigStatePublic.model_validate(service.state().as_dict())


@router.post("/move", responses=COMMAND_ERRORS)
def move(body: MoveRequest, service: RigServiceDep, user: OperatorUser) -> CommandPublic:
    """Move one axis by ``steps`` relative to its target (within its soft limits)."""
    return _answer(lambda: service.move(body.axis, body.steps, who=user.name, wait_s=body.wait_s))


@router.post("/goto", responses=COMMAND_ERRORS)
def goto(body: GotoRequest, service: RigServiceDep, user: OperatorUser) -> CommandPublic:
    """Move one axis to an absolute position (within its soft limits)."""
    return _answer(
        lambda: service.goto(body.axis, body.position, who=user.name, wait_s=body.wait_s)
    )


@router.post("/verge", responses=COMMAND_ERRORS)
def verge(body: VergeRequest, service: RigServiceDep, user: OperatorUser) -> CommandPublic:
    """Verge symmetrically: add ``steps`` to both axes (negative converges)."""
    return _answer(lambda: service.verge(body.steps, who=user.name, wait_s=body.wait_s))


@router.post("/home", responses=COMMAND_ERRORS)
def home(
    service: RigServiceDep, user: OperatorUser, body: HomeRequest | None = None
) -> CommandPublic:
    """Move both axes to 0."""
    wait_s = 0.0 if body is None else body.wait_s
    return _answer(lambda: service.home(who=user.name, wait_s=wait_s))


@router.post("/stop", responses=COMMAND_ERRORS)
async def stop(service: RigServiceDep, user: StopUser) -> CommandPublic:
    """Stop both axes at once (on threads of its own; allowed to every role but support)."""
    try:
        result = await service.stop_now(who=user.name)
    except RigError as exc:
        raise HTTPException(exc.status_code, str(exc)) from None
    return CommandPublic.model_validate(result.as_dict())


@router.post("/limits", responses=COMMAND_ERRORS)
def limits(body: LimitsRequest, service: RigServiceDep, user: OperatorUser) -> CommandPublic:
    """Set the soft limits of one axis (its current target must lie inside them)."""
    return _answer(
        lambda: service.set_limits(body.axis, body.min_steps, body.max_steps, who=user.name)
    )


@router.post("/auto-verge", responses=COMMAND_ERRORS)
def auto_verge(
    body: AutoVergeRequest, service: RigServiceDep, user: OperatorUser
) -> AutoVergePublic:
    """Verge to the position the calibration data recommends for ``distance_m``."""
    table = (
        None
        if body.table is None
        else [
            ErrorRow(r.verge_steps, r.distance_m, r.range_error_percent, line)
            for line, r in enumerate(body.table, start=1)
        ]
    )
    try:
        plan, result = service.auto_verge(
            body.distance_m, who=user.name, table=table, wait_s=body.wait_s
        )
    except RigError as exc:
        raise HTTPException(exc.status_code, str(exc)) from None
    return AutoVergePublic.model_validate({**plan.as_dict(), "command": result.as_dict()})
