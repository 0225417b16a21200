"""``RigService``: the verge steppers as the service drives them, validated and audited.

Every command goes to ``runtime.stepper`` (``hw.serial.StepperController``) after checks that
give the operator a clear answer before anything moves: the controller connected (else
``RigUnavailableError``, 503), not in ``SHUTDOWN`` (``RigConflictError``, 409), the new targets
inside the soft limits (``RigInputError``, 422). The controller checks the limits again (a ``NAK
limit`` is the same 422). Every command, carried out or refused, is one line of the audit log
(``calib_store.audit``: who, ``stepper.<action>``, when, what, the result).

Moves are acknowledged when accepted, not when they end; ``wait_s`` waits up to that long for the
motors to reach their targets. Moves, limits and auto-verge take turns (one lock: a status read,
the check and the command), while ``stop`` takes no lock and reads nothing first: it goes to the
controller at once (behind at most the one serial command in flight, a few milliseconds).
"""

from __future__ import annotations

import asyncio
import functools
import logging
import threading
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

from sqlalchemy.exc import SQLAlchemyError

from backend.live.calibration import LiveCalibration, load_calibration, verge_position
from backend.rig.angles import RigAngles, rig_angles
from backend.rig.auto_verge import AutoVergeError, AutoVergePlan, load_plan_inputs, plan_auto_verge
from backend.rig.errors import RigConflictError, RigError, RigInputError, RigUnavailableError
from backend.rig.motion import MotionWatch
from backend.runtime import RigRuntime
from backend.stereo.sensitivity import ErrorRow
from calib_store import audit
from calib_store.db import Store, StoreError
from hw.protocol import spec
from hw.serial.errors import CommandRejected, LinkDown, LinkError, LinkTimeout
from hw.serial.stepper import RigStatus, StepperController

log = logging.getLogger(__name__)

MAX_WAIT_S = 30.0
"""Longest ``wait_s`` a command accepts, seconds."""
LIMITS_MAX_AGE_S = 2.0
"""``state()`` reads the soft limits again (a ``STATUS``) when its copy is older, seconds."""
CALIBRATION_MAX_AGE_S = 2.0
"""``state()`` looks the calibration up again when its copy is older, seconds."""
STOP_SETTLE_S = 0.5
"""After a ``STOP``, the answer waits up to this long for a status showing the motors at rest
(the step in progress ends within one step period, 100 ms; ``TEL`` comes every 200 ms), seconds."""
AXIS_INDEX = {"L": 0, "R": 1}
ESTIMATING = ("exact", "predicted")
"""Choices of ``backend.live.calibration`` whose ``R_right_left`` estimates the angle here."""
Limits = tuple[tuple[int, int], tuple[int, int]]


@dataclass(frozen=True)
class RigState:
    """The steppers now.

    Attributes:
        connected: the serial link to the controller is up.
        controller: what the controller part is (and, when not connected, what is wrong).
        positions: (left, right) commanded positions, logical steps (from the latest TEL/STA).
        targets: (left, right) targets, logical steps.
        state: ``IDLE``, ``MOVING``, ``WDOG``, ``SHUTDOWN`` or ``UNKNOWN`` (nothing heard yet).
        limits: soft limits ((left min, max), (right min, max)), steps; None when unknown.
        verge_steps: the symmetric verge position S (both at S), or None.
        angles: commanded and estimated angles, degrees.
        calibration: what the live pipeline uses at this position.
    """

    connected: bool
    controller: str
    positions: tuple[int, int]
    targets: tuple[int, int]
    state: str
    limits: Limits | None
    verge_steps: int | None
    angles: RigAngles
    calibration: LiveCalibration

    def as_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {
            "connected": self.connected,
            "controller": self.controller,
            "positions": {"L": self.positions[0], "R": self.positions[1]},
            "targets": {"L": self.targets[0], "R": self.targets[1]},
            "state": self.state,
            "limits": None
            if self.limits is None
            else {"L": list(self.limits[0]), "R": list(self.limits[1])},
            "verge_steps": self.verge_steps,
            "angles": self.angles.as_dict(),
            "calibration": self.calibration.as_dict(),
        }


@dataclass(frozen=True)
class CommandResult:
    """A command the controller accepted.

    Attributes:
        action: ``move``, ``goto``, ``verge``, ``home``, ``stop``, ``limits``, ``auto_verge``.
        targets: (left, right) targets it set, steps (the stop's: where the axes hold).
        arrived: with ``wait_s``, whether the motors reached them in time; None without (the
            stop's: whether a status at rest came within ``STOP_SETTLE_S``).
        elapsed_s: from the call to the controller's acknowledgement, seconds.
        state: the steppers after it.
    """

    action: str
    targets: tuple[int, int]
    arrived: bool | None
    elapsed_s: float
    state: RigState

    def as_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {
            "action": self.action,
            "targets": {"L": self.targets[0], "R": self.targets[1]},
            "arrived": self.arrived,
            "elapsed_s": self.elapsed_s,
            "state": self.state.as_dict(),
        }


class RigService:
    """Rig control over a running ``RigRuntime`` (see the module doc).

    Args:
        runtime: the started runtime (its ``stepper`` may be None: no controller).
        store: the calibration store (audit log, calibrations for angles and auto-verge).
        rig: the rig's name in the store.
        medium: the calibration slot in use, ``air`` or ``water``.
        deg_per_step: camera yaw per logical step, degrees.
    """

    def __init__(
        self,
        runtime: RigRuntime,
        store: Store,
        *,
        rig: str,
        medium: str,
        deg_per_step: float,
    ) -> None:
        self._runtime = runtime
        self._store = store
        self.rig = rig
        self.medium = medium
        self.deg_per_step = deg_per_step
        self._command_lock = threading.Lock()
        self._cache_lock = threading.Lock()
        self._refresh_lock = threading.Lock()
        self._limits: Limits | None = None
        self._limits_at = -1e9
        self._calibration: tuple[int | None, float, LiveCalibration] | None = None
        self._stop_pool = ThreadPoolExecutor(max_workers=2, thread_name_prefix="rig-stop")
        """Threads of their own for ``stop_now``: a stop never waits for a worker thread."""
        self.motion = MotionWatch(runtime.link)
        """When the motors last moved and whether they settled since (capture sessions ask)."""

    def close(self) -> None:
        """Release the stop threads (the runtime is stopped by its owner)."""
        self._stop_pool.shutdown(wait=False, cancel_futures=True)

    # -- reads ------------------------------------------------------------------------------------

    def state(self) -> RigState:
        """Positions, targets, state, limits, angles and the calibration in use; never raises."""
        stepper = self._runtime.stepper
        connected = stepper is not None and stepper.link.connected
        if stepper is None:
            positions, targets, state = (0, 0), (0, 0), "UNKNOWN"
        else:
            positions, targets, state = stepper.positions, stepper.targets, stepper.state
        limits = self._cached_limits(stepper) if connected and stepper is not None else self._limits
        s = verge_position(positions) if state != "UNKNOWN" else None
        calibration = self._calibration_at(s)
        # A calibration made at another position says nothing about the angle at this one.
        model = calibration.model if calibration.how in ESTIMATING else None
        R = None if model is None else model.R_right_left
        angles = rig_angles(
            positions,
            targets,
            deg_per_step=self.deg_per_step,
            R_right_left=R,
            estimate_source=f"{calibration.how} ({calibration.key})",
        )
        return RigState(
            connected=connected,
            controller=self._runtime.status()["controller"].detail,
            positions=positions,
            targets=targets,
            state=state,
            limits=limits,
            verge_steps=s,
            angles=angles,
            calibration=calibration,
        )

    # -- commands ---------------------------------------------------------------------------------

    def move(self, axis: str, steps: int, *, who: str, wait_s: float = 0.0) -> CommandResult:
        """Move ``axis`` (``L``/``R``) by ``steps`` relative to its target."""
        i = _axis(axis)

        def targets(status: RigStatus) -> tuple[int, int]:
            new = list(status.targets)
            new[i] += steps
            return new[0], new[1]

        return self._carry_out(
            "move",
            {"axis": axis, "steps": steps},
            targets,
            lambda st, _: st.move(axis, steps),
            who=who,
            wait_s=wait_s,
        )

    def goto(self, axis: str, position: int, *, who: str, wait_s: float = 0.0) -> CommandResult:
        """Move ``axis`` to ``position`` (absolute, steps)."""
        i = _axis(axis)

        def targets(status: RigStatus) -> tuple[int, int]:
            new = list(status.targets)
            new[i] = position
            return new[0], new[1]

        return self._carry_out(
            "goto",
            {"axis": axis, "position": position},
            targets,
            lambda st, _: st.goto(axis, position),
            who=who,
            wait_s=wait_s,
        )

    def verge(self, steps: int, *, who: str, wait_s: float = 0.0) -> CommandResult:
        """Add ``steps`` to both targets: ``steps < 0`` converges."""
        return self._carry_out(
            "verge",
            {"steps": steps},
            lambda status: (status.targets[0] + steps, status.targets[1] + steps),
            lambda st, _: st.verge(steps),
            who=who,
            wait_s=wait_s,
        )

    def home(self, *, who: str, wait_s: float = 0.0) -> CommandResult:
        """Move both axes to 0."""
        return self._carry_out(
            "home", {}, lambda status: (0, 0), lambda st, _: st.home(), who=who, wait_s=wait_s
        )

    def stop(self, *, who: str) -> CommandResult:
        """Stop both axes at once: no lock, no status read before the ``STOP``.

        The answer describes the rig after the stop: it waits (up to ``STOP_SETTLE_S``) for a
        status at rest; ``arrived`` says whether one came (False: the state is the latest known,
        the targets still where the axes will hold).
        """
        started = time.monotonic()
        try:
            stepper = self._stepper()
            stepper.stop()
            self.motion.commanded()
        except RigError as exc:
            self._audit(who, "stop", {}, f"refused: {exc}")
            raise
        except LinkError as exc:
            error = _link_error(exc)
            self._audit(who, "stop", {}, f"refused: {error}")
            raise error from None
        elapsed = time.monotonic() - started
        self._audit(who, "stop", {"ack_s": round(elapsed, 4)}, "accepted")
        held = stepper.wait_idle(STOP_SETTLE_S)
        if not held:
            try:  # a STA at least gives the targets where the axes hold
                self._status(stepper)
            except RigError:
                pass
        state = self.state()
        return CommandResult("stop", state.targets, held, elapsed, state)

    async def stop_now(self, *, who: str) -> CommandResult:
        """``stop`` from the event loop, on threads kept for it (not the shared worker pool)."""
        loop = asyncio.get_running_loop()
        return await loop.run_in_executor(self._stop_pool, functools.partial(self.stop, who=who))

    def set_limits(self, axis: str, lo: int, hi: int, *, who: str) -> CommandResult:
        """Set the soft limits of ``axis``: ``lo <= 0 <= hi``, within +-64 steps."""
        i = _axis(axis)
        details = {"axis": axis, "min": lo, "max": hi}
        bound = spec.LIMIT_BOUND
        if not -bound <= lo <= 0 <= hi <= bound:
            error = RigInputError(
                f"limits of {axis} must satisfy -{bound} <= min <= 0 <= max <= {bound}, "
                f"got [{lo}, {hi}]"
            )
            self._audit(who, "limits", details, f"refused: {error}")
            raise error

        def check(status: RigStatus) -> None:
            target = status.targets[i]
            if not lo <= target <= hi:
                raise RigInputError(
                    f"the {axis} target {target} is outside the new limits [{lo}, {hi}]: "
                    "move it inside first"
                )

        def send(stepper: StepperController, _: RigStatus) -> None:
            stepper.set_limits(axis, lo, hi)
            with self._cache_lock:
                self._limits_at = -1e9  # read them back with the next state()

        return self._carry_out(
            "limits",
            details,
            lambda status: status.targets,
            send,
            who=who,
            wait_s=0.0,
            check=check,
        )

    def auto_verge(
        self,
        distance_m: float,
        *,
        who: str,
        table: Iterable[ErrorRow] | None = None,
        wait_s: float = 0.0,
    ) -> tuple[AutoVergePlan, CommandResult]:
        """Verge to the position the calibration data recommends for ``distance_m`` (metres).

        Returns:
            The plan (position, expected error, the calibration the pipeline will use, approved
            versions there that are not active) and the move's result.
        """
        details: dict[str, Any] = {"distance_m": distance_m, "medium": self.medium}
        plans: list[AutoVergePlan] = []

        def targets(status: RigStatus) -> tuple[int, int]:
            try:
                stereo, active, verged = load_plan_inputs(self._store, self.rig, self.medium)
            except (StoreError, SQLAlchemyError) as exc:
                raise RigUnavailableError(f"the calibration store cannot be read: {exc}") from None
            try:
                plan = plan_auto_verge(
                    distance_m,
                    medium=self.medium,
                    stereo=stereo,
                    active_stereo=active,
                    verged=verged,
                    limits=status.limits,
                    table=table,
                )
            except AutoVergeError as exc:
                raise (RigConflictError if exc.no_candidates else RigInputError)(str(exc)) from None
            plans.append(plan)
            details.update(
                verge_steps=plan.verge_steps,
                expected_error_percent=plan.recommendation.best.error_percent,
                figures=plan.figures,
                calibration=plan.calibration.key,
                not_active=list(plan.not_active),
            )
            return plan.verge_steps, plan.verge_steps

        def send(stepper: StepperController, status: RigStatus) -> None:
            s = plans[-1].verge_steps
            left, right = status.targets
            if left == right:
                if s != left:
                    stepper.verge(s - left)
            else:
                stepper.goto("L", s)
                stepper.goto("R", s)

        result = self._carry_out("auto_verge", details, targets, send, who=who, wait_s=wait_s)
        return plans[-1], result

    # -- the common path --------------------------------------------------------------------------

    def _carry_out(
        self,
        action: str,
        details: dict[str, Any],
        new_targets: Callable[[RigStatus], tuple[int, int]],
        send: Callable[[StepperController, RigStatus], None],
        *,
        who: str,
        wait_s: float,
        check: Callable[[RigStatus], None] | None = None,
    ) -> CommandResult:
        """Check, send, audit and (with ``wait_s``) wait: the path of every command but stop."""
        if not 0.0 <= wait_s <= MAX_WAIT_S:
            raise RigInputError(f"wait_s must be within 0..{MAX_WAIT_S:g} s, got {wait_s:g}")
        started = time.monotonic()
        with self._command_lock:
            try:
                stepper = self._stepper()
                status = self._status(stepper)
                if status.state == "SHUTDOWN":
                    raise RigConflictError(
                        "the controller is in SHUTDOWN (the motors are off until it is reset): "
                        f"{action} refused"
                    )
                targets = new_targets(status)
                details["from"] = list(status.positions)
                details["targets"] = list(targets)
                _check_limits(targets, status.limits)
                if check is not None:
                    check(status)
                try:
                    send(stepper, status)
                finally:  # even a failed send may have moved an axis (auto-verge sends two)
                    if action != "limits":
                        self.motion.commanded()
            except RigError as exc:
                self._audit(who, action, details, f"refused: {exc}")
                raise
            except LinkError as exc:
                error = _link_error(exc, targets=details.get("targets"))
                self._audit(who, action, details, f"refused: {error}")
                raise error from None
        elapsed = time.monotonic() - started
        self._audit(who, action, details, "accepted")
        arrived = stepper.wait_idle(wait_s) if wait_s > 0.0 else None
        return CommandResult(action, targets, arrived, elapsed, self.state())

    def _stepper(self) -> StepperController:
        stepper = self._runtime.stepper
        if stepper is None or not stepper.link.connected:
            detail = self._runtime.status()["controller"].detail
            raise RigUnavailableError(f"the canister controller is not connected ({detail})")
        return stepper

    def _status(self, stepper: StepperController) -> RigStatus:
        try:
            status = stepper.status()
        except LinkError as exc:
            raise _link_error(exc) from None
        with self._cache_lock:
            self._limits, self._limits_at = status.limits, time.monotonic()
        return status

    def _cached_limits(self, stepper: StepperController) -> Limits | None:
        with self._cache_lock:
            if time.monotonic() - self._limits_at < LIMITS_MAX_AGE_S:
                return self._limits
        if not self._refresh_lock.acquire(blocking=False):
            return self._limits  # another reader is asking the controller: use the last copy
        try:
            return self._status(stepper).limits
        except RigError:
            return self._limits
        finally:
            self._refresh_lock.release()

    def _calibration_at(self, s: int | None) -> LiveCalibration:
        now = time.monotonic()
        with self._cache_lock:
            cached = self._calibration
        if cached is not None and cached[0] == s and now - cached[1] < CALIBRATION_MAX_AGE_S:
            return cached[2]
        calibration = load_calibration(self._store, self.rig, self.medium, s)
        with self._cache_lock:
            self._calibration = (s, now, calibration)
        return calibration

    def _audit(self, who: str, action: str, details: dict[str, Any], result: str) -> None:
        """One audit line; a store that cannot take it is logged, the command stands."""
        try:
            with self._store.transaction() as session:
                audit.record(
                    session,
                    who=who,
                    action=f"stepper.{action}",
                    details={**details, "result": result},
                )
        except (StoreError, SQLAlchemyError):
            log.exception(
                "stepper.%s by %s (%s) could not be written to the audit log", action, who, result
            )


def _axis(axis: str) -> int:
    if axis not in AXIS_INDEX:
        raise RigInputError(f"axis must be 'L' (left camera) or 'R' (right camera), not {axis!r}")
    return AXIS_INDEX[axis]


def _check_limits(targets: tuple[int, int], limits: Limits) -> None:
    for axis, target, (lo, hi) in zip(AXIS_INDEX, targets, limits, strict=True):
        if not lo <= target <= hi:
            raise RigInputError(
                f"the {axis} target would be {target}, outside its soft limits [{lo}, {hi}]: "
                "nothing moved"
            )


def _link_error(exc: LinkError, *, targets: Any = None) -> RigError:
    """The rig error for a serial-link failure or a ``NAK``."""
    if isinstance(exc, CommandRejected):
        if exc.reason == "limit":
            where = "" if targets is None else f" (targets {targets})"
            return RigInputError(f"the controller refused a target outside its soft limits{where}")
        if exc.reason == "shutdown":
            return RigConflictError("the controller is in SHUTDOWN (latched until it is reset)")
        return RigError(f"the controller refused the command: {exc}")
    if isinstance(exc, LinkTimeout):
        return RigUnavailableError(f"the canister controller does not answer: {exc}")
    if isinstance(exc, LinkDown):
        return RigUnavailableError(f"the canister controller is not connected: {exc}")
    return RigUnavailableError(str(exc))
