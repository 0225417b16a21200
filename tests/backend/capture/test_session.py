"""Capture sessions without a server: real rendered chessboard pairs, a blank pair, the dataset."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from backend.calibration.board import ChessBoard
from backend.calibration.quality import REPEAT, pose_distance
from backend.capture.auto import repeated_pose
from backend.capture.detection import PairCorners, detect_pair
from backend.capture.session import MIN_PAIRS, CaptureError, CaptureSessions
from calib_store import blobs
from calib_store.db import open_store
from calib_store.models import Dataset
from hw.cameras import FramePair, open_source

BOARD = ChessBoard(9, 6, 0.034)


class Feed:
    """A pair source that returns the pair it was last given."""

    def __init__(self) -> None:
        self.pair: FramePair | None = None

    def __call__(self) -> FramePair | None:
        return self.pair


def _blank(seq: int) -> FramePair:
    image = np.full((240, 320, 3), 128, np.uint8)
    return FramePair(seq, 0.0, 0.0, image, image.copy(), (0, 0))


def test_a_pair_without_a_board_is_not_kept_and_not_an_error() -> None:
    feed = Feed()
    messages: list[dict[str, Any]] = []
    sessions = CaptureSessions(feed, publish=messages.append, wait_s=0.1)
    session = sessions.open(BOARD, medium="air", by="olga")
    feed.pair = _blank(1)
    result = sessions.grab(session.id)
    assert not result.kept and result.pairs == 0
    assert result.reason == "the 9x6 board is not whole in the left and right image"
    assert result.corners == {"left": None, "right": None}
    assert result.coverage == {"left": None, "right": None}
    assert messages[-1]["type"] == "capture" and messages[-1]["capture"]["kept"] is False
    assert "corners" not in messages[-1]["capture"]


def test_one_session_at_a_time_and_unknown_ids() -> None:
    sessions = CaptureSessions(Feed(), wait_s=0.1)
    first = sessions.open(BOARD, medium="air", by="olga")
    with pytest.raises(CaptureError, match=r"session 1 \(by olga\) is open") as exc:
        sessions.open(BOARD, medium="air", by="ivan")
    assert exc.value.status == 409
    with pytest.raises(CaptureError, match="no pairs from the cameras yet") as exc:
        sessions.grab(first.id)
    assert exc.value.status == 503
    for call in (sessions.get, sessions.grab, sessions.drop, sessions.describe):
        with pytest.raises(CaptureError, match="no capture session 7") as exc:
            call(7)
        assert exc.value.status == 404
    assert sessions.drop(first.id)["state"] == "dropped"
    for call in (sessions.get, sessions.grab, sessions.drop):
        with pytest.raises(CaptureError, match="session 1 is dropped: open a new one") as exc:
            call(first.id)
        assert exc.value.status == 409
    assert sessions.open(BOARD, medium="water", by="ivan").id == 2
    assert [(s["id"], s["state"]) for s in sessions.recent()] == [(2, "open"), (1, "dropped")]


def test_kept_pairs_grow_coverage_and_finish_into_a_pairs_dataset(
    rendered: list[FramePair], tmp_path: Path
) -> None:
    feed = Feed()
    sessions = CaptureSessions(feed, wait_s=0.1)
    session = sessions.open(BOARD, medium="air", by="olga")
    store = open_store(tmp_path / "var")
    try:
        with pytest.raises(CaptureError, match=f"at least {MIN_PAIRS}") as exc:
            sessions.finish(session.id, store, by="olga")
        assert exc.value.status == 409
        totals: list[float] = []
        results: list[Any] = []
        for pair in rendered:
            feed.pair = pair
            result = sessions.grab(session.id)
            results.append(result)
            if result.kept:
                cov = result.coverage["left"]
                assert cov is not None
                totals.append(cov.x + cov.y + cov.size + cov.skew)
                corners = result.corners["left"]
                assert corners is not None and corners.shape == (54, 2)
        again = sessions.grab(session.id)  # the same pair again: no new pair, nothing kept
        assert not again.kept and again.reason == "no new pair from the cameras"
        kept = sum(r.kept for r in results)
        assert kept >= MIN_PAIRS, [r.reason for r in results]
        assert totals == sorted(totals) and totals[-1] > totals[0]
        done = sessions.finish(session.id, store, by="olga")
        assert len(done.pairs) == kept and done.verge_steps == 0
        with store.sessions() as db:
            dataset = db.get(Dataset, done.dataset)
            assert dataset is not None
            names = blobs.manifest(dataset)
        assert "frames.csv" in names and "left/0000.png" in names and "right/0000.png" in names
        with pytest.raises(CaptureError, match=f"is finished \\(dataset {done.dataset}\\)"):
            sessions.grab(session.id)
        summary = sessions.describe(session.id)
        assert summary["state"] == "finished" and summary["dataset"] == done.dataset
        assert summary["pairs"] == kept and summary["verge_steps"] == 0
    finally:
        store.close()


def test_a_grab_of_a_pose_already_kept_is_refused_and_a_moved_board_is_kept(
    rendered: list[FramePair],
) -> None:
    """The simulated source without ``view_every`` renders one pose again and again: a grab of
    it after the first is "the board has not moved since pair N" (what the new user's 6 grabs of
    one pose should have said); the same images with a fraction of a pixel of noise too."""
    with open_source("sim://?target=chessboard&medium=air&scale=0.5") as source:
        still = [source.read(timeout=60) for _ in range(2)]
    feed = Feed()
    sessions = CaptureSessions(feed, wait_s=0.1)
    session = sessions.open(BOARD, medium="air", by="olga")
    feed.pair = still[0]
    assert sessions.grab(session.id).kept
    feed.pair = still[1]  # the sim rendered the same pose again
    again = sessions.grab(session.id)
    assert not again.kept and again.pairs == 1
    assert again.reason == (f"the board has not moved since pair {still[0].seq}: move or tilt it")
    noise = np.random.default_rng(1).normal(0.0, 2.0, still[0].left.shape)
    feed.pair = dataclasses.replace(
        still[0],
        seq=still[1].seq + 1,
        left=np.clip(still[0].left + noise, 0, 255).astype(np.uint8),
    )
    assert "has not moved since" in sessions.grab(session.id).reason
    kept = 1
    for seq, pair in enumerate(rendered[1:], start=still[1].seq + 2):  # new poses (the first
        # of ``rendered`` is the still source's pose)
        feed.pair = dataclasses.replace(pair, seq=seq)
        result = sessions.grab(session.id)
        assert "has not moved" not in result.reason
        kept += result.kept
    assert kept >= MIN_PAIRS and sessions.describe(session.id)["pairs"] == kept


def test_repeated_pose_needs_the_same_pose_in_both_images(rendered: list[FramePair]) -> None:
    first = detect_pair(rendered[0].left, rendered[0].right, BOARD)
    second = detect_pair(rendered[1].left, rendered[1].right, BOARD)
    assert first.left is not None and first.right is not None and second.both
    assert repeated_pose(first, [second, first], BOARD) == 1
    assert repeated_pose(first, [second], BOARD) is None
    half = PairCorners(first.left, second.right, first.image_size)  # left same, right moved
    assert repeated_pose(half, [first], BOARD) is None
    assert (
        pose_distance(first.left, first.left + np.float64(0.05), BOARD, first.image_size) < REPEAT
    )
