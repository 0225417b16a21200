"""The live stream to the browser: each pipeline result as a JSON header and JPEG images.

``LiveStream`` subscribes to the pipeline (its callback runs in its own thread, so the pipeline
never waits for it) and publishes each result's header through a ``backend.monitor.hub.Hub``
whose clients keep one message: a client that is still sending the previous frame finds only the
newest one when it is ready (the ones replaced are counted in ``Client.dropped``), so a slow
browser gets fewer frames, never a growing queue, and never slows the pipeline or the others.

The images of the last ``KEEP_FRAMES`` results are held in ``StreamFrame`` objects that encode
each (image, quality, lines) JPEG once, on first request, for every client that asks for it: the
default images at the default quality are encoded in the subscription's thread before the header
goes out, so twenty viewers with the default options cost one encoding per image.

On the wire (``stream_to``), after a ``hello`` text message with the options and the pipeline's
status, each frame is one text message (the header, ``"type": "frame"``, listing the images that
follow) and then one binary message per image: the image's name, a newline, the JPEG bytes
(a JPEG starts with 0xFF 0xD8, so the first newline ends the name).
"""

from __future__ import annotations

import asyncio
import json
import logging
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from fastapi.concurrency import run_in_threadpool
from starlette.websockets import WebSocket, WebSocketDisconnect

from backend.live.pipeline import LivePipeline
from backend.live.results import LiveResult
from backend.live.subscribers import Subscription
from backend.monitor.hub import Client, Hub

log = logging.getLogger(__name__)

IMAGES = ("left", "right", "disparity")
"""Images a client can ask for: the shown left and right (rectified when a calibration is used)
and the colourised disparity."""

DEFAULT_QUALITY = 80
QUALITY_RANGE = (10, 95)
MAX_FPS = 60.0
MAX_LINES = 64
KEEP_FRAMES = 4
"""Results whose images are kept for clients that have not sent them yet."""

LINE_BGR = (0, 255, 0)
"""Colour of the epipolar lines drawn on rectified images (green)."""


@dataclass(frozen=True)
class StreamOptions:
    """What one client asked for (the WebSocket's query string).

    Attributes:
        images: names from ``IMAGES``, in the order they are sent.
        quality: JPEG quality, 10-95.
        max_fps: most frames per second sent to this client; None: as many as it takes.
        lines: horizontal epipolar lines drawn across rectified left and right images (0: none);
            after rectification a scene point lies on the same row in both images.
        ack: the client sends a text message (any, e.g. "ack") when it has shown a frame, and
            the next frame waits for it: newest-only end to end, whatever the buffers between
            (without it a slow link's socket buffers may hold a frame or two more).
    """

    images: tuple[str, ...] = IMAGES
    quality: int = DEFAULT_QUALITY
    max_fps: float | None = None
    lines: int = 0
    ack: bool = False

    def __post_init__(self) -> None:
        unknown = [name for name in self.images if name not in IMAGES]
        if unknown or len(set(self.images)) != len(self.images):
            raise ValueError(
                f"images must be distinct names among {', '.join(IMAGES)}, got "
                f"{','.join(self.images) or 'none'}"
            )
        low, high = QUALITY_RANGE
        if not low <= self.quality <= high:
            raise ValueError(f"quality must be within {low}..{high}, got {self.quality}")
        if self.max_fps is not None and not 0.0 < self.max_fps <= MAX_FPS:
            raise ValueError(f"max_fps must be within 0..{MAX_FPS:g} (> 0), got {self.max_fps}")
        if not 0 <= self.lines <= MAX_LINES:
            raise ValueError(f"lines must be within 0..{MAX_LINES}, got {self.lines}")

    @classmethod
    def parse(
        cls,
        images: str | None,
        quality: int,
        max_fps: float | None,
        lines: int,
        ack: bool = False,
    ) -> StreamOptions:
        """Options from query values (``images`` comma-separated; empty or None: all).

        Raises:
            ValueError: an unknown image name or a value out of range.
        """
        names = tuple(n.strip() for n in (images or "").split(",") if n.strip()) or IMAGES
        return cls(names, quality, max_fps, lines, ack)

    def as_dict(self) -> dict[str, Any]:
        """The JSON object of the options."""
        return {
            "images": list(self.images),
            "quality": self.quality,
            "max_fps": self.max_fps,
            "lines": self.lines,
            "ack": self.ack,
        }


def draw_epipolar_lines(image: np.ndarray, lines: int) -> np.ndarray:
    """A copy of ``image`` with ``lines`` evenly spaced horizontal lines (rows), 1 px wide.

    Args:
        image: (h, w) grey or (h, w, 3) BGR uint8 rectified image.
        lines: how many lines.

    Returns:
        (h, w, 3) BGR uint8.
    """
    out = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image.copy()
    height = out.shape[0]
    for k in range(lines):
        row = round((k + 0.5) * height / lines)
        out[row, :] = LINE_BGR
    return out


class StreamFrame:
    """One result and its JPEGs, each encoded once on first request (thread-safe).

    Args:
        result: the pipeline's result.
    """

    def __init__(self, result: LiveResult) -> None:
        self.result = result
        self.header: dict[str, Any] = {"type": "frame", "time": result.t_left, **result.stats()}
        self._jpegs: dict[tuple[str, int, int], bytes | None] = {}
        self._lock = threading.Lock()

    def cached(self, name: str, quality: int, lines: int) -> tuple[bool, bytes | None]:
        """(whether it was encoded already, the bytes) of one image, without encoding."""
        key = self._key(name, quality, lines)
        with self._lock:
            return key in self._jpegs, self._jpegs.get(key)

    def jpeg(self, name: str, quality: int, lines: int = 0) -> bytes | None:
        """Image ``name`` as JPEG bytes (None when the result has no such image).

        Lines are only drawn on rectified left and right images.
        """
        key = self._key(name, quality, lines)
        with self._lock:  # one encoding per key, even when many clients ask at once
            if key not in self._jpegs:
                self._jpegs[key] = self._encode(name, quality, key[2])
            return self._jpegs[key]

    def _key(self, name: str, quality: int, lines: int) -> tuple[str, int, int]:
        drawn = lines if self.result.rectified and name != "disparity" else 0
        return name, quality, drawn

    def _encode(self, name: str, quality: int, lines: int) -> bytes | None:
        if lines == 0:
            return self.result.jpeg(name, quality=quality)
        image = self.result.left if name == "left" else self.result.right
        ok, data = cv2.imencode(
            ".jpg", draw_epipolar_lines(image, lines), [cv2.IMWRITE_JPEG_QUALITY, quality]
        )
        return data.tobytes() if ok else None


class LiveStream:
    """The pipeline's results for WebSocket clients (see the module docstring).

    Args:
        pipeline: the running live pipeline.
        keep: results whose images are kept for clients.

    Attributes:
        hub: the fan-out of headers, one message per client.
        published: results published to at least one client.
    """

    def __init__(self, pipeline: LivePipeline, *, keep: int = KEEP_FRAMES) -> None:
        self.pipeline = pipeline
        self.hub = Hub(client_queue=1)
        self._keep = keep
        self._frames: OrderedDict[int, StreamFrame] = OrderedDict()
        self._lock = threading.Lock()
        self._subscription: Subscription[LiveResult] | None = None
        self.published = 0

    def start(self, loop: asyncio.AbstractEventLoop) -> None:
        """Deliver to clients on ``loop`` (the application's event loop) from now on."""
        self.hub.bind(loop)
        self._subscription = self.pipeline.subscribe(self._publish)

    def stop(self) -> None:
        """Stop taking results (idempotent)."""
        if self._subscription is not None:
            self._subscription.close()

    def frame(self, index: int) -> StreamFrame | None:
        """The kept frame of result ``index``, or None when it is gone (or never came)."""
        with self._lock:
            return self._frames.get(index)

    def _publish(self, result: LiveResult) -> None:
        """The subscription's callback (its own thread): keep the frame, publish its header."""
        if not self.hub.clients:
            return  # nobody watching: encode nothing
        frame = StreamFrame(result)
        for name in IMAGES:  # the common request, ready before any client asks
            frame.jpeg(name, DEFAULT_QUALITY)
        with self._lock:
            self._frames[result.index] = frame
            while len(self._frames) > self._keep:
                self._frames.popitem(last=False)
        self.published += 1
        self.hub.publish({"index": result.index})


class ClientCounts:
    """What one WebSocket client was sent and missed.

    Attributes:
        sent: frames sent.
        missed: frames it missed because it was still busy with an earlier one (slow link).
        skipped: frames left out to keep to its ``max_fps``.
    """

    def __init__(self) -> None:
        self.sent = 0
        self.missed = 0
        self.skipped = 0

    def as_dict(self) -> dict[str, int]:
        """The JSON object of the counts."""
        return {"sent": self.sent, "missed": self.missed, "skipped": self.skipped}


async def stream_to(websocket: WebSocket, stream: LiveStream, options: StreamOptions) -> None:
    """Send frames to an accepted ``websocket`` until it closes (the route's body).

    Sending and reading run side by side: a client that stops reading blocks only its own sends,
    and its close is noticed even then.
    """
    async with stream.hub.subscribe() as client:
        status = await run_in_threadpool(stream.pipeline.status)
        await websocket.send_json(
            {"type": "hello", "options": options.as_dict(), "status": status.as_dict()}
        )
        acks = asyncio.Event()
        sender = asyncio.ensure_future(_send_frames(websocket, stream, client, options, acks))
        closed = asyncio.ensure_future(_until_closed(websocket, acks))
        try:
            await asyncio.wait({sender, closed}, return_when=asyncio.FIRST_COMPLETED)
        finally:
            sender.cancel()
            closed.cancel()
        if sender.done() and not sender.cancelled() and sender.exception() is not None:
            error = sender.exception()
            if not isinstance(error, WebSocketDisconnect | RuntimeError | OSError):
                log.error("live stream client failed", exc_info=error)


async def _send_frames(
    websocket: WebSocket,
    stream: LiveStream,
    client: Client,
    options: StreamOptions,
    acks: asyncio.Event,
) -> None:
    counts = ClientCounts()
    interval = 0.0 if options.max_fps is None else 1.0 / options.max_fps
    next_at, evicted = 0.0, 0
    while True:
        wait = next_at - time.monotonic()
        if wait > 0:  # too soon for this client: what replaces the newest meanwhile is skipped
            before = client.dropped
            await asyncio.sleep(wait)
            counts.skipped += client.dropped - before
        text = await client.get()
        next_at = time.monotonic() + interval
        frame = stream.frame(json.loads(text)["index"])
        if frame is None:  # already gone from the kept frames: this client is far behind
            evicted += 1
            continue
        counts.missed = client.dropped - counts.skipped + evicted
        images = []
        for name in options.images:
            done, data = frame.cached(name, options.quality, options.lines)
            if not done:
                data = await run_in_threadpool(frame.jpeg, name, options.quality, options.lines)
            if data is not None:
                images.append((name, data))
        header = {
            **frame.header,
            "images": [name for name, _ in images],
            "sent_at": time.time(),
            "client": counts.as_dict(),
        }
        await websocket.send_text(json.dumps(header, allow_nan=False, separators=(",", ":")))
        for name, data in images:
            await websocket.send_bytes(name.encode() + b"\n" + data)
        counts.sent += 1
        if options.ack:  # frames that come before the client is ready replace each other
            await acks.wait()
            acks.clear()


async def _until_closed(websocket: WebSocket, acks: asyncio.Event) -> None:
    """Read what the client sends until it disconnects; each message is an acknowledgement."""
    try:
        while (await websocket.receive())["type"] != "websocket.disconnect":
            acks.set()
    except (WebSocketDisconnect, RuntimeError):
        return
