"""The monitor as a route dependency (``MonitorDep``), started by the application's lifespan."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends
from starlette.requests import HTTPConnection

from backend.monitor.service import Monitor


async def get_monitor(conn: HTTPConnection) -> Monitor:
    """The telemetry, alarms and dives service of the running application (``async``: it never
    blocks, so FastAPI runs it on the event loop instead of a worker thread)."""
    monitor: Monitor = conn.app.state.monitor
    return monitor


MonitorDep = Annotated[Monitor, Depends(get_monitor)]
