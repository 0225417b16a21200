"""Read-only views of the rig: stepper positions, telemetry and the latest frames."""

from __future__ import annotations

import math

from fastapi import APIRouter, HTTPException, Response
from pydantic import BaseModel

from backend.api.deps import RuntimeDep
from hw.serial.telemetry import TelemetrySample

router = APIRouter(prefix="/api/rig", tags=["rig"])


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
