"""The auto mode: keep a pair when the board is steady and the view adds coverage (real rendered
chessboard pairs, a real thread watching a pair source)."""

from __future__ import annotations

import dataclasses
import re
import time
from collections.abc import Callable
from typing import Any

import pytest

from backend.capture.auto import auto_reason
from backend.capture.detection import PairCorners, detect_pair
from backend.capture.session import CaptureSessions
from hw.cameras import FramePair
from tests.backend.capture.test_session import BOARD, Feed

HANG_S = 60.0
"""A test gives up after this long (a hang guard, not a performance limit)."""


@pytest.fixture(scope="module")
def good(rendered: list[FramePair]) -> list[tuple[FramePair, PairCorners]]:
    """The rendered pairs whose board shows whole in both images, with their detections."""
    found = [(p, detect_pair(p.left, p.right, BOARD)) for p in rendered]
    usable = [(p, c) for p, c in found if c.both]
    assert len(usable) >= 2
    return usable


def _wait(until: Callable[[], bool], what: str) -> None:
    deadline = time.monotonic() + HANG_S
    while not until():
        assert time.monotonic() < deadline, f"never {what}"
        time.sleep(0.01)


def test_steady_and_new_is_kept_moving_or_known_is_not(
    good: list[tuple[FramePair, PairCorners]],
) -> None:
    (_, first), (_, second) = good[0], good[1]
    assert first.left is not None
    assert auto_reason(None, first, [], BOARD) == (
        "board steadiness not known yet: waiting for the next pair"
    )
    assert auto_reason(first, first, [], BOARD) == ""
    assert re.fullmatch(
        r"board not steady: moved \d+ px since the previous pair \(<= 2\)",
        auto_reason(first, second, [], BOARD),
    )
    assert auto_reason(first, first, [first.left], BOARD) == (
        "no new coverage: the view is like a kept one (move or tilt the board)"
    )
    assert auto_reason(second, second, [first.left], BOARD) == ""
    none = PairCorners(first.left, None, first.image_size)
    assert auto_reason(first, none, [], BOARD) == "the 9x6 board is not whole in the right image"
    assert auto_reason(none, first, [], BOARD) == (
        "board not steady: it was not whole in the previous pair"
    )


def test_the_auto_mode_keeps_each_steady_new_pose_once(
    good: list[tuple[FramePair, PairCorners]],
) -> None:
    feed = Feed()
    messages: list[dict[str, Any]] = []
    sessions = CaptureSessions(feed, publish=messages.append, wait_s=0.1)
    session = sessions.open(BOARD, medium="air", by="olga")
    assert sessions.set_auto(session.id, True).to_dict()["auto"] is True
    seq = 0

    def show(pair: FramePair) -> None:
        nonlocal seq
        seq += 1
        feed.pair = dataclasses.replace(pair, seq=seq)
        _wait(lambda: session.auto_checked == seq, f"looked at pair {seq}")

    reasons = []
    for pair, _ in good[:2]:
        for _ in range(3):  # the same pose three times: moving (first), kept, no new coverage
            show(pair)
            reasons.append(session.to_dict()["auto_reason"])
    assert [r.split(":")[0] for r in reasons] == [
        "board steadiness not known yet",
        "",
        "no new coverage",
        "board not steady",
        "",
        "no new coverage",
    ]
    _wait(lambda: len(session.kept) == 2, "kept two pairs")
    assert [k.pair.seq for k in session.kept] == [2, 5]
    assert [m["capture"]["auto"] for m in messages] == [True, True]
    assert messages[-1]["capture"]["pairs"] == 2
    assert sessions.set_auto(session.id, False).to_dict()["auto"] is False
    sessions.drop(session.id)
