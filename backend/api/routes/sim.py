"""The built-in simulated controller's knobs: heat it, cool it, flood it (training, demos, tests).

Only when the service's serial port is the built-in simulator (``VERGECAL_SERIAL=sim[?...]``):
409 otherwise, so a real canister is never "simulated" by mistake. Changes are audited.
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

from fastapi import APIRouter, HTTPException
from pydantic import BaseModel, ConfigDict, Field

from backend.api.deps import CurrentUser, OperatorUser, RuntimeDep, StoreDep
from backend.sim_controller import (
    MAX_LEAK,
    MAX_TIME_SCALE,
    MIN_TIME_SCALE,
    SimKnobs,
    knobs_of,
    turn_knobs,
)
from calib_store import audit
from hw.serial.firmware_sim import FirmwareSim

router = APIRouter(prefix="/api/sim", tags=["sim"])


class SimControllerState(BaseModel):
    """The simulated canister now: compute load, the medium's temperature, leak, humidity, speed."""

    load: float
    ambient_c: float
    leak: float
    rh_pct: float
    time_scale: float
    medium: str
    state: str


def _knob(low: float, high: float, what: str) -> Any:
    """An optional number in ``low..high`` (strict: ``true`` is not 1)."""
    return Field(default=None, ge=low, le=high, strict=True, description=what)


class SimControllerChange(BaseModel):
    """What to change (the fields left out stay as they are; numbers only)."""

    model_config = ConfigDict(extra="forbid")

    load: float | None = _knob(0.0, 1.0, "compute load 0..1")
    ambient_c: float | None = _knob(-5.0, 60.0, "the water's or air's temperature, C")
    leak: float | None = _knob(0.0, MAX_LEAK, "humidity rise, %RH per minute; 0 stops")
    rh_pct: float | None = _knob(0.0, 100.0, "set the canister's humidity now, %")
    time_scale: float | None = _knob(MIN_TIME_SCALE, MAX_TIME_SCALE, "physics time per second")


def _sim(runtime: RuntimeDep) -> FirmwareSim:
    if runtime.sim is None:
        raise HTTPException(
            409, "the controller is not the built-in simulator (VERGECAL_SERIAL is not sim)"
        )
    return runtime.sim


def _state(sim: FirmwareSim) -> SimControllerState:
    knobs = asdict(knobs_of(sim))
    return SimControllerState(**knobs, medium=sim.physics.medium, state=sim.state)


@router.get("/controller")
def sim_controller(user: CurrentUser, runtime: RuntimeDep) -> SimControllerState:
    """The simulated controller's knobs (409 when the controller is not the simulator)."""
    return _state(_sim(runtime))


@router.put("/controller")
def change_sim_controller(
    user: OperatorUser, runtime: RuntimeDep, store: StoreDep, body: SimControllerChange
) -> SimControllerState:
    """Change the simulated controller's load, ambient, leak, humidity or time scale
    (operators; audited ``sim.controller``; 409 when the controller is not the simulator)."""
    sim = _sim(runtime)
    given = body.model_dump(exclude_none=True)
    before = asdict(knobs_of(sim))
    try:
        turn_knobs(sim, SimKnobs(**given))
    except ValueError as exc:
        raise HTTPException(422, str(exc)) from None
    with store.transaction() as session:
        details = {"changed": given, "before": {k: before[k] for k in given}}
        audit.record(session, who=user.name, action="sim.controller", details=details)
    return _state(sim)
