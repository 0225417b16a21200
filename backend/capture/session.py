"""Capture sessions: pairs grabbed from the live source, kept when both cameras see the board.

A session lives in the service's memory (``CaptureSessions``, one open session at a time: the
service drives one rig); it is lost when the service stops, and the last ``RECENT`` closed ones
(finished or dropped) are remembered without their images. Each grab takes the newest pair of the
source that is newer than the last grab's and **still**: captured after the last move of the
steppers ended, with both cameras at the settled position (``backend.rig.motion``); it waits up to
``GRAB_WAIT_S`` for one. It finds the board in both images (``backend.capture.detection``) and
keeps the pair only when the whole board shows in both, the pair is at the session's verge
position (the first kept pair's; both cameras at one symmetric position S) and the board has moved
since every kept pair (``backend.capture.auto.repeated_pose``: not the same pose in both
images). ``finish`` stores the kept pairs as a dataset, the same as an upload of a pairs folder
(``left/NNNN.png`` + ``right/NNNN.png`` + ``frames.csv``, ``backend.jobs.uploads.store_folder``), so
a stereo job runs on it.

In ``auto`` mode a thread of the session watches every new pair and keeps one by itself when the
board is steady and the view adds coverage (``backend.capture.auto``); manual grabs still work.
"""

from __future__ import annotations

import collections
import csv
import dataclasses
import datetime
import io
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from backend.calibration.board import ChessBoard
from backend.calibration.coverage import Coverage, coverage
from backend.capture.auto import auto_reason, not_whole, repeated_pose
from backend.capture.detection import PairCorners, detect_pair
from backend.jobs.uploads import store_folder
from backend.live.calibration import verge_position
from backend.rig.motion import Motion
from calib_store.db import Store
from hw.cameras import FramePair
from hw.cameras.pairs import FRAMES_COLUMNS, FRAMES_CSV, frames_csv_row

MIN_PAIRS = 3
"""Kept pairs a session needs to be finished (the stereo calibration's own minimum)."""

MAX_PAIRS = 200
"""Kept pairs a session holds at most (each pair stays in memory until ``finish``)."""

GRAB_WAIT_S = 5.0
"""How long a grab waits for a pair newer than the last grab's, seconds (the simulated rig
renders one in about 1.5 s at half size)."""

AUTO_PERIOD_S = 0.2
"""The auto mode looks at a new pair at most this often, seconds (bounds its CPU)."""

RECENT = 20
"""Closed sessions remembered (their summary, not their images)."""

_POLL_S = 0.01
log = logging.getLogger(__name__)
SIDES = ("left", "right")

Publish = Callable[[dict[str, Any]], None]
PairSource = Callable[[], FramePair | None]
MotionSource = Callable[[], Motion]


class CaptureError(Exception):
    """A request a session cannot take; one line, with the HTTP status it deserves."""

    def __init__(self, message: str, *, status: int) -> None:
        super().__init__(message)
        self.status = status


@dataclass(frozen=True)
class KeptPair:
    """One kept pair: its images and the corners found in them.

    Attributes:
        pair: the frame pair as the source gave it.
        corners: the detection (both sides found).
    """

    pair: FramePair
    corners: PairCorners


@dataclass(frozen=True)
class GrabResult:
    """What one grab found.

    Attributes:
        session: the session's id.
        seq: the grabbed pair's ``seq``, or None when no new pair came.
        kept: the pair was kept (the whole board in both images).
        reason: why it was not kept ("" when kept).
        corners: side -> (N, 2) float64 pixels, or None where the board was not found.
        pairs: kept pairs of the session after this grab.
        coverage: side -> coverage of the kept views, or None before the first kept pair.
        verge_steps: (left, right) stepper positions of the pair, logical steps, or None.
        auto: kept by the auto mode (not by a grab request).
    """

    session: int
    seq: int | None
    kept: bool
    reason: str
    corners: dict[str, np.ndarray | None]
    pairs: int
    coverage: dict[str, Coverage | None]
    verge_steps: tuple[int, int] | None
    auto: bool = False

    def to_dict(self, *, with_corners: bool = True) -> dict[str, Any]:
        """JSON form (corners as lists of [x, y] pixels unless ``with_corners`` is False)."""
        data: dict[str, Any] = {
            "session": self.session,
            "seq": self.seq,
            "kept": self.kept,
            "reason": self.reason,
            "found": {s: c is not None for s, c in self.corners.items()},
            "pairs": self.pairs,
            "coverage": coverage_dict(self.coverage),
            "verge_steps": None if self.verge_steps is None else list(self.verge_steps),
            "auto": self.auto,
        }
        if with_corners:
            data["corners"] = {
                s: None if c is None else c.round(3).tolist() for s, c in self.corners.items()
            }
        return data


@dataclass(frozen=True)
class Finished:
    """A finished session's dataset.

    Attributes:
        session: the session's id.
        dataset: the store's dataset id (for ``POST /api/jobs``).
        pairs: the pair names in the dataset.
        verge_steps: the symmetric verge position S of every pair (one per session), or None when
            neither the source nor the controller knows it.
    """

    session: int
    dataset: int
    pairs: list[str]
    verge_steps: int | None


def coverage_dict(by_side: dict[str, Coverage | None]) -> dict[str, Any]:
    """JSON form of side -> coverage."""
    return {s: None if c is None else c.to_dict() for s, c in by_side.items()}


def _utc_now() -> datetime.datetime:
    return datetime.datetime.now(datetime.UTC)


@dataclass
class CaptureSession:
    """One capture session (mutable; guarded by its lock).

    Attributes:
        id: the session's id (1, 2, ... per service run).
        board: the chessboard (``square`` in metres).
        medium: ``"air"`` or ``"water"``: what the pairs are taken through.
        created_by: user name.
        auto_checked: pairs the auto mode has looked at.
        auto_reason: why the auto mode did not keep the last pair it looked at ("" when it kept
            it, or before the first).
        verge_steps: (left, right) position of the session's pairs (the first kept one's).
        state: ``open``, ``finished`` or ``dropped``.
        dataset: the dataset id of a finished session.
    """

    id: int
    board: ChessBoard
    medium: str
    created_by: str
    created_at: datetime.datetime = field(default_factory=_utc_now)
    grabs: int = 0
    kept: list[KeptPair] = field(default_factory=list)
    last_seq: int | None = None
    auto_checked: int = 0
    auto_reason: str = ""
    verge_steps: tuple[int, int] | None = None
    state: str = "open"
    dataset: int | None = None
    closed_at: datetime.datetime | None = None
    auto_stop: threading.Event | None = field(default=None, repr=False)
    lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def coverage(self) -> dict[str, Coverage | None]:
        """Side -> coverage of the kept views, or None before the first kept pair."""
        if not self.kept:
            return {side: None for side in SIDES}
        size = self.kept[0].corners.image_size
        views = {
            "left": [k.corners.left for k in self.kept if k.corners.left is not None],
            "right": [k.corners.right for k in self.kept if k.corners.right is not None],
        }
        return {side: coverage(views[side], self.board, size) for side in SIDES}

    def to_dict(self) -> dict[str, Any]:
        """JSON form (without images)."""
        return {
            "id": self.id,
            "board": f"{self.board.cols}x{self.board.rows}",
            "square_m": self.board.square,
            "medium": self.medium,
            "created_by": self.created_by,
            "created_at": self.created_at.isoformat(),
            "grabs": self.grabs,
            "pairs": len(self.kept),
            "min_pairs": MIN_PAIRS,
            "auto": self.auto_stop is not None,
            "auto_checked": self.auto_checked,
            "auto_reason": self.auto_reason,
            "state": self.state,
            "dataset": self.dataset,
            "closed_at": None if self.closed_at is None else self.closed_at.isoformat(),
            "verge_steps": verge_position(self.verge_steps),
            "coverage": coverage_dict(self.coverage()),
            "kept": [
                {
                    "seq": k.pair.seq,
                    "verge_steps": None if k.pair.verge_steps is None else list(k.pair.verge_steps),
                }
                for k in self.kept
            ],
        }


class CaptureSessions:
    """The service's capture sessions: at most one open at a time, the last ``RECENT`` closed.

    Args:
        source: returns the newest frame pair, or None before the first (``latest_pair``).
        publish: called with a ``{"type": "capture", ...}`` message after every grab (the hub).
        wait_s: how long a grab waits for a still pair newer than the last grab's, seconds.
        motion: the steppers' motion now (``RigService.motion.motion``); None: no controller
            (the pairs' own ``verge_steps`` only).
    """

    def __init__(
        self,
        source: PairSource,
        *,
        publish: Publish | None = None,
        wait_s: float = GRAB_WAIT_S,
        motion: MotionSource | None = None,
    ) -> None:
        self._source = source
        self._wait_s = wait_s
        self._publish = publish
        self._motion = motion
        self._lock = threading.Lock()
        self._sessions: dict[int, CaptureSession] = {}
        self._closed: collections.OrderedDict[int, dict[str, Any]] = collections.OrderedDict()
        self._next_id = 1

    def open(self, board: ChessBoard, *, medium: str, by: str) -> CaptureSession:
        """Open a session (409 while another one is open)."""
        with self._lock:
            if self._sessions:
                other = next(iter(self._sessions.values()))
                raise CaptureError(
                    f"capture session {other.id} (by {other.created_by}) is open: finish or "
                    "delete it first (one session at a time)",
                    status=409,
                )
            session = CaptureSession(self._next_id, board, medium, by)
            self._sessions[session.id] = session
            self._next_id += 1
            return session

    def get(self, session_id: int) -> CaptureSession:
        """The open session with this id (409 if it is closed, 404 if unknown)."""
        with self._lock:
            found = self._sessions.get(session_id)
            closed = self._closed.get(session_id)
        if found is not None:
            return found
        if closed is not None:
            done = f" (dataset {closed['dataset']})" if closed["dataset"] is not None else ""
            raise CaptureError(
                f"capture session {session_id} is {closed['state']}{done}: open a new one",
                status=409,
            )
        raise CaptureError(f"no capture session {session_id}", status=404)

    def describe(self, session_id: int) -> dict[str, Any]:
        """JSON form of an open or recently closed session (404 if unknown)."""
        with self._lock:
            found = self._sessions.get(session_id)
            closed = self._closed.get(session_id)
        if found is not None:
            return found.to_dict()
        if closed is not None:
            return closed
        raise CaptureError(f"no capture session {session_id}", status=404)

    def recent(self) -> list[dict[str, Any]]:
        """JSON forms of the open session and the last ``RECENT`` closed ones, newest first."""
        with self._lock:
            open_now = list(self._sessions.values())
            closed = list(self._closed.values())
        described = [s.to_dict() for s in open_now] + closed
        return sorted(described, key=lambda d: -int(d["id"]))

    def drop(self, session_id: int) -> dict[str, Any]:
        """Close a session and forget its pairs (404 unknown, 409 already closed); its summary."""
        return self._close(self.get(session_id), "dropped")

    def _close(
        self, session: CaptureSession, state: str, dataset: int | None = None
    ) -> dict[str, Any]:
        with self._lock:
            if self._sessions.pop(session.id, None) is None:
                raise CaptureError(f"capture session {session.id} is closed", status=409)
        with session.lock:
            _stop_auto(session)
            session.state, session.dataset, session.closed_at = state, dataset, _utc_now()
            summary = session.to_dict()
            session.kept = []  # the images go (into the store, when finished)
        with self._lock:
            self._closed[session.id] = summary
            while len(self._closed) > RECENT:
                self._closed.popitem(last=False)
        return summary

    def close(self) -> None:
        """Stop the auto mode of every session (the service is stopping)."""
        with self._lock:
            sessions = list(self._sessions.values())
        for session in sessions:
            with session.lock:
                _stop_auto(session)

    def _still(self, pair: FramePair) -> tuple[FramePair, str]:
        """``pair`` (with the controller's positions when it has none) and why it is not still
        ("" when it is: taken after the last move ended, at the settled position)."""
        if self._motion is None:
            return pair, ""
        motion = self._motion()
        if not motion.known:
            return pair, ""
        if not motion.settled:
            return pair, "the rig is moving: waiting for it to settle"
        if pair.t_left < motion.since:
            return pair, "pair from before the move ended: waiting for a new pair"
        if pair.verge_steps is None:
            return dataclasses.replace(pair, verge_steps=motion.positions), ""
        if tuple(pair.verge_steps) != motion.positions:
            return pair, (
                f"the pair was taken at verge steps {list(pair.verge_steps)}, the motors are at "
                f"{list(motion.positions)}: waiting for a new pair"
            )
        return pair, ""

    def _newer_pair(self, last_seq: int | None) -> tuple[FramePair | None, str]:
        """The newest still pair newer than ``last_seq``, or the last one seen and why it is not
        still, or (None, "") when no new pair came within the wait."""
        deadline = time.monotonic() + self._wait_s
        seen: tuple[FramePair | None, str] = (None, "")
        while True:
            pair = self._source()
            if pair is not None and pair.seq != last_seq:
                pair, why = self._still(pair)
                if not why:
                    return pair, ""
                seen = (pair, why)
            if time.monotonic() >= deadline:
                return seen
            time.sleep(_POLL_S)

    def grab(self, session_id: int) -> GrabResult:
        """Grab the newest still pair into the session (503 no camera pairs; 409 session full)."""
        session = self.get(session_id)
        with session.lock:
            _check_room(session)
            pair, why = self._newer_pair(session.last_seq)
            if pair is None and self._source() is None:
                raise CaptureError("no pairs from the cameras yet (see /api/health)", status=503)
            session.grabs += 1
            if pair is None:
                result = self._result(session, None, None, "no new pair from the cameras")
            elif why:
                session.last_seq = pair.seq
                result = self._result(session, pair, None, why)
            else:
                session.last_seq = pair.seq
                where = _wrong_position(pair, session)
                if where:
                    result = self._result(session, pair, None, where)
                else:
                    corners = detect_pair(pair.left, pair.right, session.board)
                    why = _why_not(corners, session) or _repeated(corners, session)
                    result = self._keep(session, pair, corners, why)
        self._send(result)
        return result

    def set_auto(self, session_id: int, on: bool) -> CaptureSession:
        """Start or stop the session's auto mode (404 no session; 409 session full or closed)."""
        session = self.get(session_id)
        with session.lock:
            if not on:
                _stop_auto(session)
            elif session.auto_stop is None:
                _check_room(session)
                stop = threading.Event()
                session.auto_stop = stop
                thread = threading.Thread(
                    target=self._auto_loop,
                    args=(session, stop),
                    name=f"capture-auto-{session.id}",
                    daemon=True,
                )
                thread.start()
        return session

    def _auto_loop(self, session: CaptureSession, stop: threading.Event) -> None:
        previous: PairCorners | None = None
        seen: int | None = None
        while not stop.is_set():
            pair = self._source()
            if pair is None or pair.seq == seen:
                stop.wait(_POLL_S)
                continue
            seen = pair.seq
            try:
                result = self._auto_step(session, stop, pair, previous)
            except Exception:  # a bug or a library error: say so, keep watching
                log.exception("capture session %d: the auto mode failed on a pair", session.id)
                result = None
            previous = None if result is None else result[0]
            if result is not None and result[1] is not None:
                self._send(result[1])
            stop.wait(AUTO_PERIOD_S)

    def _auto_step(
        self,
        session: CaptureSession,
        stop: threading.Event,
        pair: FramePair,
        previous: PairCorners | None,
    ) -> tuple[PairCorners | None, GrabResult | None]:
        pair, why = self._still(pair)
        if not why:
            with session.lock:
                why = _wrong_position(pair, session)
        if why:  # not a pair to keep, nor to judge the next one's steadiness by
            with session.lock:
                if not stop.is_set():
                    session.auto_reason = why
                    session.auto_checked += 1
            return None, None
        corners = detect_pair(pair.left, pair.right, session.board)
        with session.lock:
            if stop.is_set():
                return corners, None
            result = None
            if len(session.kept) >= MAX_PAIRS:
                _stop_auto(session)
                session.auto_reason = f"the session holds {MAX_PAIRS} pairs, the most it takes"
            else:
                kept_left = [k.corners.left for k in session.kept if k.corners.left is not None]
                reason = auto_reason(previous, corners, kept_left, session.board)
                session.auto_reason = reason or _why_not(corners, session)
                if not session.auto_reason:
                    session.grabs += 1
                    session.last_seq = pair.seq
                    result = self._keep(session, pair, corners, "", auto=True)
            session.auto_checked += 1  # last: a reader that sees the count sees the rest
            return corners, result

    def _keep(
        self,
        session: CaptureSession,
        pair: FramePair,
        corners: PairCorners,
        reason: str,
        *,
        auto: bool = False,
    ) -> GrabResult:
        if not reason:
            session.kept.append(KeptPair(pair, corners))
            if session.verge_steps is None and pair.verge_steps is not None:
                session.verge_steps = (int(pair.verge_steps[0]), int(pair.verge_steps[1]))
        return self._result(session, pair, corners, reason, auto=auto)

    def _send(self, result: GrabResult) -> None:
        if self._publish is not None:
            self._publish({"type": "capture", "capture": result.to_dict(with_corners=False)})

    @staticmethod
    def _result(
        session: CaptureSession,
        pair: FramePair | None,
        corners: PairCorners | None,
        reason: str,
        *,
        auto: bool = False,
    ) -> GrabResult:
        return GrabResult(
            session=session.id,
            seq=None if pair is None else pair.seq,
            kept=not reason,
            reason=reason,
            corners={
                "left": None if corners is None else corners.left,
                "right": None if corners is None else corners.right,
            },
            pairs=len(session.kept),
            coverage=session.coverage(),
            verge_steps=None if pair is None else pair.verge_steps,
            auto=auto,
        )

    def finish(self, session_id: int, store: Store, *, by: str) -> Finished:
        """Store the kept pairs as a dataset and close the session (409 too few pairs)."""
        session = self.get(session_id)
        with session.lock:
            if len(session.kept) < MIN_PAIRS:
                raise CaptureError(
                    f"capture session {session_id} has {len(session.kept)} kept pair(s), a "
                    f"stereo calibration needs at least {MIN_PAIRS}: grab more views of the board",
                    status=409,
                )
            _stop_auto(session)
            files = dataset_files(session.kept)
            s = verge_position(session.verge_steps)
            where = "" if s is None else f" at S={s}"
            notes = f"capture session {session_id} by {by}: {len(session.kept)} pairs{where}"
            upload = store_folder(store, files, notes=notes)
        self._close(session, "finished", upload.dataset_id)
        return Finished(
            session=session_id, dataset=upload.dataset_id, pairs=upload.pairs, verge_steps=s
        )


def _stop_auto(session: CaptureSession) -> None:
    """Stop the session's auto mode (the caller holds its lock)."""
    if session.auto_stop is not None:
        session.auto_stop.set()
        session.auto_stop = None


def _check_room(session: CaptureSession) -> None:
    if len(session.kept) >= MAX_PAIRS:
        raise CaptureError(
            f"capture session {session.id} holds {MAX_PAIRS} pairs, the most it takes: finish it",
            status=409,
        )


def _why_not(corners: PairCorners, session: CaptureSession) -> str:
    if corners.both:
        if session.kept and corners.image_size != session.kept[0].corners.image_size:
            return (
                f"the images are {corners.image_size}, the session's are "
                f"{session.kept[0].corners.image_size}"
            )
        return ""
    return not_whole(corners, session.board)


def _repeated(corners: PairCorners, session: CaptureSession) -> str:
    """Why ``corners`` repeat the pose of a kept pair ("" when they do not)."""
    index = repeated_pose(corners, [k.corners for k in session.kept], session.board)
    if index is None:
        return ""
    return f"the board has not moved since pair {session.kept[index].pair.seq}: move or tilt it"


def _wrong_position(pair: FramePair, session: CaptureSession) -> str:
    """Why ``pair`` cannot join the session by its verge position ("" when it can)."""
    steps = pair.verge_steps
    if steps is None:
        return ""
    if steps[0] != steps[1]:
        return (
            f"the cameras are at different positions (L {steps[0]}, R {steps[1]}): a session's "
            "pairs are taken with both at one verge position S"
        )
    if session.verge_steps is not None and tuple(steps) != session.verge_steps:
        return (
            f"the pair is at verge position S={steps[0]}, the session's pairs are at "
            f"S={session.verge_steps[0]}: move back there, or finish this session and open "
            "another one for this position"
        )
    return ""


def _png(image: np.ndarray) -> bytes:
    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise CaptureError("cannot encode a pair as PNG", status=500)
    return data.tobytes()


def dataset_files(kept: list[KeptPair]) -> dict[str, bytes]:
    """The files of a pairs folder of ``kept`` (``hw.cameras.recorder``'s layout): name -> bytes."""
    files: dict[str, bytes] = {}
    table = io.StringIO()
    writer = csv.writer(table)
    writer.writerow(FRAMES_COLUMNS)
    for index, item in enumerate(kept):
        name = f"{index:04d}"
        pair = item.pair
        files[f"left/{name}.png"] = _png(pair.left)
        files[f"right/{name}.png"] = _png(pair.right)
        writer.writerow(frames_csv_row(name, pair.seq, pair.t_left, pair.t_right, pair.verge_steps))
    files[FRAMES_CSV] = table.getvalue().encode()
    return files
