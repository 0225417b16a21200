"""Canister telemetry: stored history for charts, the latest sample, and the live WebSocket."""

from __future__ import annotations

import asyncio
import time
from typing import Annotated, Any

from fastapi import APIRouter, Query, WebSocket, WebSocketDisconnect
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel

from backend.api.deps import CurrentUser, StoreDep
from backend.api.errors import invalid
from backend.api.routes.rig import TelemetryPublic
from backend.monitor.deps import MonitorDep
from backend.monitor.recorder import LINK_CHANNEL, SOURCE, STEP_CHANNELS
from backend.monitor.rules import CHANNELS
from backend.monitor.service import Monitor
from calib_store import telemetry

router = APIRouter(prefix="/api/telemetry", tags=["telemetry"])
ws_router = APIRouter(prefix="/api/ws", tags=["telemetry"])

UNITS: dict[str, str] = {**CHANNELS, **dict.fromkeys(STEP_CHANNELS, "steps"), LINK_CHANNEL: ""}
"""Every stored channel with its unit."""
MAX_SPAN_S = 366 * 86400.0
MAX_POINTS = 5000
DEFAULT_SPAN_S = 3600.0


class ChannelPublic(BaseModel):
    """A stored telemetry channel."""

    channel: str
    unit: str


class SeriesPublic(BaseModel):
    """One channel down-sampled to buckets (columns, as uPlot takes them); empty buckets left out.

    ``time`` is each bucket's start (UTC seconds), ``bucket_s`` the bucket width.
    """

    channel: str
    unit: str
    bucket_s: float
    time: list[float]
    min: list[float]
    max: list[float]
    mean: list[float]
    count: list[int]


class HistoryPublic(BaseModel):
    """Stored telemetry of ``[start, end)`` (UTC seconds) in at most ``points`` buckets."""

    start: float
    end: float
    points: int
    series: list[SeriesPublic]


class RecorderPublic(BaseModel):
    """What the telemetry recorder has done (rows written, waiting, lost, gaps)."""

    samples: int
    rows_written: int
    batches: int
    pending: int
    dropped: int
    write_errors: int
    gaps: int
    in_gap: bool
    last_sample_s: float | None


class LatestPublic(BaseModel):
    """The newest sample (None before the first), its age in seconds, the link and recorder."""

    sample: TelemetryPublic | None
    age_s: float | None
    connected: bool
    recorder: RecorderPublic


@router.get("/channels")
def channels(user: CurrentUser) -> list[ChannelPublic]:
    """The telemetry channels and their units."""
    return [ChannelPublic(channel=name, unit=unit) for name, unit in UNITS.items()]


@router.get("")
def history(
    user: CurrentUser,
    store: StoreDep,
    channel: Annotated[list[str], Query(description="repeat for several")] = ["cpu_c"],  # noqa: B006
    start: Annotated[float | None, Query(description="UTC seconds; default end - 1 h")] = None,
    end: Annotated[float | None, Query(description="UTC seconds; default now")] = None,
    points: Annotated[int, Query(ge=1, le=MAX_POINTS)] = 600,
) -> HistoryPublic:
    """Stored telemetry of each ``channel`` in ``[start, end)``, min/max/mean per bucket."""
    unknown = [name for name in channel if name not in UNITS]
    if unknown:
        raise invalid(
            "query",
            "channel",
            f"unknown channel {unknown[0]!r}: one of {', '.join(UNITS)}",
            value=unknown[0],
        )
    t1 = time.time() if end is None else end
    t0 = t1 - DEFAULT_SPAN_S if start is None else start
    if not 0.0 <= t0 < t1 or t1 - t0 > MAX_SPAN_S or t1 > 1e11:
        raise invalid("query", "start", "need 0 <= start < end, at most a year apart (UTC seconds)")
    series = []
    for name in dict.fromkeys(channel):
        s = telemetry.query(store, SOURCE, name, t0, t1, max_points=points)
        series.append(
            SeriesPublic(
                channel=name,
                unit=UNITS[name],
                bucket_s=s.bucket_s,
                time=s.time.tolist(),
                min=s.min.tolist(),
                max=s.max.tolist(),
                mean=s.mean.tolist(),
                count=s.count.tolist(),
            )
        )
    return HistoryPublic(start=t0, end=t1, points=points, series=series)


def _latest(monitor: Monitor) -> LatestPublic:
    sample = monitor.latest()
    link = monitor.runtime.link
    return LatestPublic(
        sample=None if sample is None else TelemetryPublic.model_validate(sample.as_dict()),
        age_s=None if sample is None else max(time.time() - sample.t_host_s, 0.0),
        connected=link is not None and link.connected,
        recorder=RecorderPublic.model_validate(monitor.recorder.stats(), from_attributes=True),
    )


@router.get("/latest")
async def latest(user: CurrentUser, monitor: MonitorDep) -> LatestPublic:
    """The newest telemetry sample, how old it is, and whether the controller is connected."""
    # async: memory only, never blocking (no worker-thread hop)
    return _latest(monitor)


def _hello(monitor: Monitor, user_name: str) -> dict[str, Any]:
    return {
        "type": "hello",
        "user": user_name,
        "latest": _latest(monitor).model_dump(mode="json"),
        "alarms": [alarm.as_json() for alarm in monitor.alarms.active()],
        "dive_id": monitor.dives.current_id,
    }


@ws_router.websocket("/telemetry")
async def telemetry_ws(websocket: WebSocket, user: CurrentUser, monitor: MonitorDep) -> None:
    """Live telemetry: a ``hello``, then every ``sample``, ``alarm``, ``gap``, ``dive`` change.

    Authenticated with ``?token=``. A client slower than the messages loses its oldest ones.
    """
    await websocket.accept()
    async with monitor.hub.subscribe() as client:
        await websocket.send_json(await run_in_threadpool(_hello, monitor, user.name))
        closed = asyncio.ensure_future(_until_closed(websocket))
        try:
            while True:
                message = asyncio.ensure_future(client.get())
                await asyncio.wait({message, closed}, return_when=asyncio.FIRST_COMPLETED)
                if closed.done():
                    message.cancel()
                    return
                await websocket.send_text(message.result())
        except (WebSocketDisconnect, RuntimeError):
            return  # the client went away during a send
        finally:
            closed.cancel()


async def _until_closed(websocket: WebSocket) -> None:
    """Read (and ignore) what the client sends until it disconnects."""
    try:
        while (await websocket.receive())["type"] != "websocket.disconnect":
            pass
    except (WebSocketDisconnect, RuntimeError):
        return
