"""``LivePipeline``: the live path of ARCHITECTURE.md in its own thread.

It polls a source callable for the newest pair (``RigRuntime.latest_pair``), never a queue: a
pair that was replaced before the pipeline took it is dropped and counted (the gap in ``seq``).
Each pair goes through the stages of ``backend.live.frame`` with the calibration for its verge
position (``backend.live.calibration``), and the frozen ``LiveResult`` is published: kept as the
latest result (``latest``, ``wait_result`` for the WebSocket publisher) and offered to each
subscriber's own thread (``subscribe``), so no subscriber can hold the pipeline up.

The calibration is re-read when the verge position changes, when ``reload()`` is called (e.g. by
the route that activates a version), and every ``reload_interval_s`` seconds (default 2 s), so a
newly activated version is picked up without a restart.

A source that raises, returns None, returns garbage (not a pair, images of the wrong type, shape
or dtype) or stops delivering new pairs never stops the thread: the status says what is wrong and
processing resumes when good pairs come back. Faults that happen before the source callable (the
cameras' bad frames and failures, which ``RigRuntime`` refuses and counts) reach the status
through the optional ``faults`` callable: they count as garbage and source errors too.
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from backend.live.calibration import LiveCalibration, verge_position, with_frame_size
from backend.live.frame import FrameProcessor
from backend.live.messages import message_of
from backend.live.results import LiveResult, LiveStatus
from backend.live.settings import LiveSettings, SettingsBox
from backend.live.subscribers import Subscription

log = logging.getLogger(__name__)

CalibrationLoader = Callable[[int | None, bool], LiveCalibration]
"""(verge position S or None, allow_extrapolation) -> the calibration to use."""

POLL_S = 0.005
"""How often the source is asked for a newer pair while none is there, seconds."""

ERROR_BACKOFF_S = 0.2
"""Pause after the source raised, seconds."""

STALE_AFTER_S = 3.0
"""Default of ``stale_after_s``, seconds."""

FPS_WINDOW = 30
"""Results the frame rate is computed over."""


class SourceFaults(Protocol):
    """Faults counted upstream of the source callable (``backend.runtime.CameraFaults``)."""

    @property
    def bad_frames(self) -> int: ...
    @property
    def failures(self) -> int: ...
    @property
    def detail(self) -> str: ...


class GarbageFrameError(ValueError):
    """The source returned something that is not a usable stereo pair."""


def check_pair(pair: Any) -> tuple[int, float, float, np.ndarray, np.ndarray, Any]:
    """(seq, t_left, t_right, left, right, verge_steps) of a ``FramePair``-like object.

    Raises:
        GarbageFrameError: not a pair, or its images are not two uint8 (h, w) / (h, w, 3) arrays of
            one shape, or its times are not numbers.
    """
    try:
        seq, t_left, t_right = int(pair.seq), float(pair.t_left), float(pair.t_right)
        left, right, steps = pair.left, pair.right, pair.verge_steps
    except (AttributeError, TypeError, ValueError) as exc:
        raise GarbageFrameError(f"not a frame pair: {type(pair).__name__} ({exc})") from None
    for side, image in (("left", left), ("right", right)):
        if not isinstance(image, np.ndarray):
            raise GarbageFrameError(f"the {side} image is a {type(image).__name__}, not an array")
        if image.dtype != np.uint8 or image.ndim not in (2, 3) or image.size == 0:
            raise GarbageFrameError(
                f"the {side} image is {image.dtype} {image.shape}, not uint8 (h, w[, 3])"
            )
        if image.ndim == 3 and image.shape[2] != 3:
            raise GarbageFrameError(f"the {side} image has {image.shape[2]} channels, not 3")
    if left.shape != right.shape:
        raise GarbageFrameError(f"left and right differ in shape: {left.shape} vs {right.shape}")
    if steps is not None:
        try:
            steps = (int(steps[0]), int(steps[1]))
        except (TypeError, ValueError, IndexError):
            raise GarbageFrameError(f"verge_steps {steps!r} is not (left, right) steps") from None
    return seq, t_left, t_right, left, right, steps


class LivePipeline:
    """The live stereo pipeline thread.

    Args:
        source: returns the newest pair (``FramePair``) or None; called from the pipeline thread.
        calibration: the calibration loader (``store_loader``), or None: raw images only.
        settings: the initial settings (changed later with ``update_settings``).
        stale_after_s: no new pair for this long: the status says the source has stopped.
        faults: returns the cameras' fault counts since the start (``RigRuntime.camera_faults``),
            or None; new bad frames count as garbage, new failures as source errors, and the
            status says what happened until a good pair is processed.

    Example:
        >>> pipeline = LivePipeline(runtime.latest_pair, store_loader(store, "default", "water"))
        >>> pipeline.start()                                   # doctest: +SKIP
        >>> result = pipeline.wait_result(after=0, timeout=2)  # doctest: +SKIP
    """

    def __init__(
        self,
        source: Callable[[], Any],
        calibration: CalibrationLoader | None = None,
        *,
        settings: LiveSettings | None = None,
        stale_after_s: float = STALE_AFTER_S,
        faults: Callable[[], SourceFaults] | None = None,
    ) -> None:
        self._source = source
        self._faults = faults
        self._faults_seen = (0, 0)
        self._stale_after_s = stale_after_s
        self._loader = calibration
        self.settings = SettingsBox(settings)
        self._processor = FrameProcessor()
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._reload = threading.Event()
        self._thread: threading.Thread | None = None
        self._subscribers: list[Subscription[LiveResult]] = []
        self._latest: LiveResult | None = None
        self._calibration: LiveCalibration | None = None
        self._calibration_at = 0.0
        self._calibration_for: tuple[int | None, bool] | None = None
        self._state, self._detail = "starting", "not started"
        self._logged_problem: str | None = None
        self._processed = self._dropped = self._garbage = self._source_errors = 0
        self._done: collections.deque[float] = collections.deque(maxlen=FPS_WINDOW)

    # -- life cycle -------------------------------------------------------------------------------

    def start(self) -> None:
        """Start the thread (once)."""
        if self._thread is not None:
            raise RuntimeError("the live pipeline was started already")
        self._thread = threading.Thread(target=self._run, name="live-pipeline", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the thread and the subscribers' threads; idempotent."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
        for sub in list(self._subscribers):
            sub.close()
        self._set_state("stopped", "stopped")
        with self._cond:
            self._cond.notify_all()

    def reload(self) -> None:
        """Re-read the calibration before the next pair (a version was activated)."""
        self._reload.set()

    def update_settings(self, **changes: Any) -> LiveSettings:
        """Change settings while running (see ``SettingsBox.update``); the next pair uses them.

        Raises:
            ValueError: an unknown field or a bad value (nothing changes).
        """
        return self.settings.update(**changes)

    # -- what publishers ask ----------------------------------------------------------------------

    def subscribe(self, callback: Callable[[LiveResult], object]) -> Subscription[LiveResult]:
        """Call ``callback`` with every result it can keep up with, in its own thread.

        Returns:
            The subscription; ``close()`` it to stop.
        """
        sub: Subscription[LiveResult] = Subscription(callback)
        with self._cond:
            self._subscribers.append(sub)
        return sub

    def latest(self) -> LiveResult | None:
        """The newest result, or None before the first."""
        with self._cond:
            return self._latest

    def wait_result(self, *, after: int = 0, timeout: float = 1.0) -> LiveResult | None:
        """The newest result whose ``index`` is above ``after``, waiting up to ``timeout`` s.

        Returns:
            The result, or None when none came in time (or the pipeline stopped).
        """
        deadline = time.monotonic() + timeout
        with self._cond:
            while self._latest is None or self._latest.index <= after:
                left = deadline - time.monotonic()
                if left <= 0 or self._stop.is_set():
                    return None
                self._cond.wait(left)
            return self._latest

    def status(self) -> LiveStatus:
        """The health and figures of the pipeline."""
        with self._cond:
            latest = self._latest
            return LiveStatus(
                state=self._state,
                detail=self._detail,
                processed=self._processed,
                dropped=self._dropped,
                garbage=self._garbage,
                source_errors=self._source_errors,
                fps=self._fps(),
                last=None if latest is None else latest.stats(),
            )

    # -- the thread -------------------------------------------------------------------------------

    def _set_state(self, state: str, detail: str) -> None:
        """Set the status; log a new problem once (WARNING) and the recovery from it (INFO).

        The cameras failing every retry, or garbage pair after pair, is one problem: the status
        may pass through "waiting" between two tries, the log does not repeat it.
        """
        with self._cond:
            if state == "error" and detail != self._logged_problem:
                log.warning("live pipeline: %s", detail)
                self._logged_problem = detail
            elif state == "running" and self._logged_problem is not None:
                log.info("live pipeline: running again (%s)", detail)
                self._logged_problem = None
            self._state, self._detail = state, detail

    def _fps(self) -> float:
        if len(self._done) < 2 or self._done[-1] <= self._done[0]:
            return 0.0
        return (len(self._done) - 1) / (self._done[-1] - self._done[0])

    def _run(self) -> None:
        last_pair: Any = None
        last_key: tuple[int, float] | None = None
        last_new = time.monotonic()
        source_failed = False
        self._set_state("waiting", "no pair from the source yet")
        while not self._stop.is_set():
            self._take_faults()
            try:
                pair = self._source()
            except Exception as exc:  # the source is someone else's code: report, retry
                self._source_errors += 1
                source_failed = True
                self._set_state("error", f"the source failed: {message_of(exc)}")
                self._stop.wait(ERROR_BACKOFF_S)
                continue
            if source_failed:
                source_failed = False
                self._set_state("waiting", "the source answers again")
            if pair is None:
                self._set_state("waiting", "the source has no pair")
                self._stop.wait(POLL_S)
                continue
            if pair is last_pair:
                self._idle(last_new)
                continue
            last_pair = pair
            try:
                seq, t_left, t_right, left, right, steps = check_pair(pair)
            except GarbageFrameError as exc:
                self._garbage += 1
                self._set_state("error", f"garbage from the source: {exc}")
                self._stop.wait(POLL_S)
                continue
            if last_key is not None and (seq, t_left) == last_key:
                self._idle(last_new)  # the same pair again, in a new object
                continue
            if last_key is not None and seq > last_key[0] + 1:
                self._dropped += seq - last_key[0] - 1
            last_key, last_new = (seq, t_left), time.monotonic()  # lower seq: a reopened source
            try:
                self._process(seq, t_left, t_right, left, right, steps)
            except Exception as exc:  # a bug in a stage: report it, keep the thread alive
                log.exception("live pipeline stage failed")
                self._set_state("error", f"processing failed: {message_of(exc)}")
            last_new = time.monotonic()  # idle from the end of the work: a slow pair is not a stop

    def _take_faults(self) -> None:
        """Count the cameras' new bad frames and failures, and say what the last one was."""
        if self._faults is None:
            return
        try:
            faults = self._faults()
            bad, failures, detail = int(faults.bad_frames), int(faults.failures), faults.detail
        except Exception:  # someone else's code: never let it stop the thread
            log.exception("live pipeline: reading the source's faults failed")
            return
        seen_bad, seen_failures = self._faults_seen
        if (bad, failures) == (seen_bad, seen_failures):
            return
        self._faults_seen = (bad, failures)
        with self._cond:
            self._garbage += max(bad - seen_bad, 0)
            self._source_errors += max(failures - seen_failures, 0)
        self._set_state("error", f"the cameras: {detail}")

    def _idle(self, last_new: float) -> None:
        """Nothing new from the source: say so after ``stale_after_s``, then wait a poll."""
        idle = time.monotonic() - last_new
        if idle > self._stale_after_s and self._state != "error":
            self._set_state("waiting", f"no new pair for {idle:.0f} s")
        self._stop.wait(POLL_S)

    def _current_calibration(self, s: int | None, settings: LiveSettings) -> LiveCalibration:
        wanted = (s, settings.allow_extrapolation)
        now = time.monotonic()
        due = (
            self._calibration is None
            or wanted != self._calibration_for
            or self._reload.is_set()
            or now - self._calibration_at >= settings.reload_interval_s
        )
        if due:
            self._reload.clear()
            if self._loader is None:
                calibration = LiveCalibration(
                    None, (), "none", s, "none", ("no calibration source",)
                )
            else:
                calibration = self._loader(s, settings.allow_extrapolation)
            if self._calibration is None or calibration.key != self._calibration.key:
                log.info("live pipeline calibration: %s (%s)", calibration.key, calibration.how)
            self._calibration, self._calibration_for, self._calibration_at = (
                calibration,
                wanted,
                now,
            )
        assert self._calibration is not None
        return self._calibration

    def _process(
        self,
        seq: int,
        t_left: float,
        t_right: float,
        left: np.ndarray,
        right: np.ndarray,
        steps: tuple[int, int] | None,
    ) -> None:
        t0 = time.perf_counter()
        settings = self.settings.get()
        calibration = self._current_calibration(verge_position(steps), settings)
        calibration = with_frame_size(calibration, (left.shape[1], left.shape[0]))
        load_ms = 1000.0 * (time.perf_counter() - t0)
        frame = self._processor.process(left, right, calibration, settings)
        if frame.rectified:  # arrays the pipeline made: published read-only
            for array in (frame.left, frame.right, frame.disparity, frame.disparity_bgr):
                if array is not None:
                    array.setflags(write=False)
        total_ms = 1000.0 * (time.perf_counter() - t0)
        with self._cond:
            self._processed += 1
            self._done.append(time.monotonic())
            index = 1 if self._latest is None else self._latest.index + 1
            result = LiveResult(
                index=index,
                seq=seq,
                t_left=t_left,
                t_right=t_right,
                skew_ms=1000.0 * (t_left - t_right),
                verge_steps=steps,
                calibration=calibration,
                left=frame.left,
                right=frame.right,
                rectified=frame.rectified,
                disparity=frame.disparity,
                disparity_bgr=frame.disparity_bgr,
                scale=frame.scale,
                search=frame.search,
                focal_px=frame.focal_px,
                baseline_m=frame.baseline_m,
                cloud=frame.cloud,
                stages_ms=(("calibration", load_ms), *frame.stages_ms),
                total_ms=total_ms,
                fps=self._fps(),
                dropped=self._dropped,
                warnings=(*calibration.warnings, *frame.warnings),
                error=frame.error,
            )
            self._latest = result
            subscribers = [s for s in self._subscribers if not s.closed]
            self._subscribers = subscribers
            # the state with the result, under one lock: a reader woken by the result (or
            # reading the status after it) never sees the state of the pair before
            if frame.error is not None:
                self._set_state("error", frame.error)
            else:
                self._set_state("running", f"pair {seq} with calibration {calibration.key}")
            self._cond.notify_all()
        for sub in subscribers:
            sub.offer(result)
