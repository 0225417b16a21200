"""Capture sessions without a server: real rendered chessboard pairs, a blank pair, the dataset."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from backend.calibration.board import ChessBoard
from backend.capture.session import MIN_PAIRS, CaptureError, CaptureSessions
from calib_store import blobs
from calib_store.db import open_store
from calib_store.models import Dataset
from hw.cameras import FramePair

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
