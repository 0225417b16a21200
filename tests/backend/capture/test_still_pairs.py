"""Only still pairs join a session: taken after the last move ended, both cameras at the settled
position, the session's one verge position (a real ``MotionWatch`` fed controller lines, real
rendered chessboard pairs)."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import pytest

from backend.capture.session import CaptureSessions
from backend.rig.motion import SETTLE_S, MotionWatch
from calib_store.db import open_store
from hw.cameras import FramePair
from hw.protocol.framing import Message
from tests.backend.capture.test_session import BOARD, Feed


def tel(left: int, right: int, *, targets: tuple[int, int] | None = None) -> Message:
    """A ``TEL`` line of the controller at (left, right), at rest unless ``targets`` differ."""
    lt, rt = targets if targets is not None else (left, right)
    state = "IDLE" if (lt, rt) == (left, right) else "MOVING"
    fields = f"t=1 cpu=30.0 ssd=30.0 bat=25.0 air=22 rh=40 v=12.00 l={left} r={right}"
    args = (*fields.split(), f"lt={lt}", f"rt={rt}", f"st={state}", "bad=0")
    return Message(1, "TEL", args)


def at(pair: FramePair, seq: int, steps: tuple[int, int] | None, t: float) -> FramePair:
    return dataclasses.replace(pair, seq=seq, verge_steps=steps, t_left=t, t_right=t)


@pytest.fixture
def still(rendered: list[FramePair]) -> FramePair:
    return rendered[0]


def test_the_watch_knows_moving_from_settled() -> None:
    watch = MotionWatch(None)
    assert not watch.motion().known
    watch.observe(tel(0, 0))
    assert watch.motion().settled and watch.motion().positions == (0, 0)
    watch.commanded()  # accepted, no status yet: moving
    assert not watch.motion().settled
    watch.observe(tel(-1, 0, targets=(-2, -2)))
    assert not watch.motion().settled
    before = time.time()
    watch.observe(tel(-2, -2))
    motion = watch.motion()
    assert motion.settled and motion.positions == (-2, -2)
    assert motion.since >= before + SETTLE_S
    watch.observe(tel(-2, -2))  # still at rest: the still time does not move on
    assert watch.motion().since == motion.since


def test_a_grab_waits_out_the_move_and_takes_no_pair_from_before_it(still: FramePair) -> None:
    feed, watch = Feed(), MotionWatch(None)
    sessions = CaptureSessions(feed, wait_s=0.1, motion=watch.motion)
    session = sessions.open(BOARD, medium="air", by="olga")
    watch.observe(tel(0, 0))
    watch.commanded()
    feed.pair = at(still, 90, (0, 0), time.time())  # taken while the move starts
    moving = sessions.grab(session.id)
    assert not moving.kept and moving.reason == "the rig is moving: waiting for it to settle"
    watch.observe(tel(-2, -2))
    feed.pair = at(still, 91, (0, 0), time.time() - 1.0)  # rendered before the move ended
    old = sessions.grab(session.id)
    assert not old.kept and old.seq == 91
    assert old.reason == "pair from before the move ended: waiting for a new pair"
    since = watch.motion().since
    feed.pair = at(still, 92, (0, 0), since + 0.01)  # after, but at the old position
    stale = sessions.grab(session.id)
    assert not stale.kept and "taken at verge steps [0, 0], the motors are at [-2, -2]" in (
        stale.reason
    )
    feed.pair = at(still, 93, (-2, -2), since + 0.02)
    fresh = sessions.grab(session.id)
    assert fresh.kept, fresh.reason
    assert fresh.verge_steps == (-2, -2)
    assert [k.pair.seq for k in session.kept] == [93]


class Arriving(Feed):
    """A source whose next pair arrives after a few looks (while a grab waits)."""

    def __init__(self, first: FramePair, then: FramePair) -> None:
        super().__init__()
        self.pair, self.then, self.looks = first, then, 0

    def __call__(self) -> FramePair | None:
        self.looks += 1
        if self.looks == 5:
            self.pair = self.then
        return self.pair


def test_a_grab_takes_the_first_still_pair_that_comes_within_its_wait(
    still: FramePair,
) -> None:
    watch = MotionWatch(None)
    watch.observe(tel(-1, -1))
    since = watch.motion().since
    feed = Arriving(at(still, 1, (-1, -1), since - 1.0), at(still, 2, (-1, -1), since + 0.01))
    sessions = CaptureSessions(feed, wait_s=30.0, motion=watch.motion)
    session = sessions.open(BOARD, medium="air", by="olga")
    result = sessions.grab(session.id)
    assert result.kept and result.seq == 2, result.reason
    assert feed.looks >= 5


def test_one_position_per_session_and_both_cameras_at_it(
    rendered: list[FramePair], tmp_path: Path
) -> None:
    feed, watch = Feed(), MotionWatch(None)
    sessions = CaptureSessions(feed, wait_s=0.05, motion=watch.motion)
    session = sessions.open(BOARD, medium="air", by="olga")
    watch.observe(tel(-2, 0))
    t = watch.motion().since + 0.01
    feed.pair = at(rendered[0], 1, (-2, 0), t)
    apart = sessions.grab(session.id)
    assert not apart.kept
    assert apart.reason.startswith("the cameras are at different positions (L -2, R 0)")
    watch.commanded()
    watch.observe(tel(-1, -1))
    t = watch.motion().since + 0.01
    seq = 1
    for pair in rendered:  # a source without positions: the controller's are recorded
        seq += 1
        feed.pair = at(pair, seq, None, t)
        sessions.grab(session.id)
    assert len(session.kept) >= 3
    assert {k.pair.verge_steps for k in session.kept} == {(-1, -1)}
    assert session.to_dict()["verge_steps"] == -1
    watch.commanded()
    watch.observe(tel(-2, -2))
    feed.pair = at(rendered[0], seq + 1, (-2, -2), watch.motion().since + 0.01)
    elsewhere = sessions.grab(session.id)
    assert not elsewhere.kept
    assert "at verge position S=-2, the session's pairs are at S=-1" in elsewhere.reason
    store = open_store(tmp_path / "var")
    try:
        done = sessions.finish(session.id, store, by="olga")
    finally:
        store.close()
    assert done.verge_steps == -1
    summary = sessions.describe(session.id)
    assert summary["state"] == "finished" and summary["dataset"] == done.dataset
    assert summary["verge_steps"] == -1 and summary["pairs"] == len(done.pairs)
