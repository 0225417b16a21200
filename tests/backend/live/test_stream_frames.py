"""The stream's parts without a server: options, epipolar lines, one encoding per frame, fan-out.

A real ``LivePipeline`` (synthetic textured pairs, an ideal pinhole calibration) feeds a real
``LiveStream`` whose hub delivers on an event loop of the test.
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import Iterator
from contextlib import AsyncExitStack

import cv2
import numpy as np
import pytest

from backend.live import LivePipeline
from backend.live.stream import IMAGES, LiveStream, StreamFrame, StreamOptions, draw_epipolar_lines
from tests.backend.live.test_pipeline import NO_CLOUD, calibration, fixed, pair

CLIENTS = 20


@pytest.fixture
def pipeline() -> Iterator[LivePipeline]:
    """A pipeline on a source whose pair changes at every call (so it always has a new one)."""
    calls = iter(range(1, 10**9))
    live = LivePipeline(lambda: pair(next(calls)), fixed(calibration()), settings=NO_CLOUD)
    live.start()
    yield live
    live.stop()


def test_options_parse_and_check() -> None:
    assert StreamOptions.parse(None, 80, None, 0) == StreamOptions()
    assert StreamOptions.parse(" disparity, left ", 30, 2.0, 4, True).images == (
        "disparity",
        "left",
    )
    for images, quality, max_fps, lines, words in [
        ("top", 80, None, 0, "images must be"),
        ("left,left", 80, None, 0, "images must be"),
        (None, 5, None, 0, "quality must be within 10..95"),
        (None, 80, 0.0, 0, "max_fps"),
        (None, 80, float("nan"), 0, "max_fps"),
        (None, 80, None, 65, "lines must be within 0..64"),
    ]:
        with pytest.raises(ValueError, match=words):
            StreamOptions.parse(images, quality, max_fps, lines)


def test_epipolar_lines_are_evenly_spaced_rows() -> None:
    grey = np.full((100, 40), 7, np.uint8)
    drawn = draw_epipolar_lines(grey, 4)
    assert drawn.shape == (100, 40, 3) and grey.max() == 7  # a copy, in colour
    rows = np.flatnonzero((drawn == (0, 255, 0)).all(axis=2).all(axis=1))
    assert rows.tolist() == [12, 38, 62, 88]  # (k + 0.5) * 100 / 4, rounded half to even


def test_a_frame_encodes_each_image_once(pipeline: LivePipeline) -> None:
    result = pipeline.wait_result(timeout=60)
    assert result is not None and result.rectified
    frame = StreamFrame(result)
    assert frame.cached("left", 80, 0) == (False, None)
    first = frame.jpeg("left", 80)
    assert first is not None and frame.jpeg("left", 80) is first
    assert frame.cached("left", 80, 0) == (True, first)
    lined = frame.jpeg("left", 80, 6)
    assert lined is not None and lined != first
    assert frame.jpeg("disparity", 80, 6) is frame.jpeg("disparity", 80)  # no lines there
    image = cv2.imdecode(np.frombuffer(first, np.uint8), cv2.IMREAD_UNCHANGED)
    assert image is not None and image.shape[:2] == result.left.shape[:2]
    assert frame.header["type"] == "frame" and frame.header["time"] == result.t_left
    assert frame.header["index"] == result.index


def test_every_client_gets_the_newest_header_and_one_encoding_serves_them(
    pipeline: LivePipeline,
) -> None:
    stream = LiveStream(pipeline)

    async def run() -> tuple[list[int], int, int]:
        stream.start(asyncio.get_running_loop())
        async with AsyncExitStack() as stack:
            clients = [
                await stack.enter_async_context(stream.hub.subscribe()) for _ in range(CLIENTS)
            ]
            slow, fast = clients[0], clients[1:]
            firsts = [json.loads(await c.get())["index"] for c in fast]
            # the slow client takes nothing for a while: its queue keeps one header
            target = max(firsts) + 3
            while True:
                latest = [json.loads(await c.get())["index"] for c in fast]
                if min(latest) >= target:
                    break
            newest = json.loads(await slow.get())["index"]
            return latest, newest, slow.dropped

    try:
        latest, newest, dropped = asyncio.run(run())
    finally:
        stream.stop()
    assert newest >= max(latest) and dropped >= 3  # only the newest, the rest counted
    frame = stream.frame(newest)
    assert frame is not None and frame.result.index == newest
    for name in IMAGES:  # the defaults were encoded before the header went out
        assert frame.cached(name, 80, 0)[0]
    assert stream.published >= 4
