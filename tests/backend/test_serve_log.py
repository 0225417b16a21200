"""The log of ``vergecal serve`` as a process: ISO time, level and logger on every line, one line
per problem however often the rig retries, and nothing at ERROR for a refused WebSocket."""

from __future__ import annotations

import json
import re
import time
from pathlib import Path

import pytest
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from tests.backend.serve_process import login, serving, wait_for

LINE = re.compile(
    r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}[+-]\d\d:\d\d (DEBUG|INFO|WARNING|ERROR|CRITICAL) "
    r"[\w.]+: "
)
"""The start of every line: ISO 8601 time with its offset, level, logger."""

MISSING = {
    "VERGECAL_SERIAL": "/dev/ttyNONE",
    "VERGECAL_CAMERAS": "v4l2:///dev/video9,/dev/video10",
    "VERGECAL_VIEWER": "false",
}
"""The trial's settings: cameras and a controller that are not there."""


@pytest.mark.slow
def test_missing_hardware_and_refused_websockets_through_serve(tmp_path: Path) -> None:
    with serving(tmp_path, **MISSING) as base:
        token = login(base)
        for _ in range(3):
            with pytest.raises(InvalidStatus) as refused:
                connect(base.replace("http://", "ws://") + "/api/ws/live?token=garbage")
            assert refused.value.response.status_code == 401
        for _ in range(300):  # the cameras retried every 2 s: three failures at least
            status = json.loads(wait_for(base, "/api/live/status", token))
            if status["source_errors"] >= 3:
                break
            time.sleep(0.1)
        assert status["source_errors"] >= 3, status

    lines = (tmp_path / "serve.log").read_text().splitlines()
    assert lines and all(LINE.match(line) for line in lines), lines
    assert not [line for line in lines if " ERROR " in line or " CRITICAL " in line], lines
    denied = [line for line in lines if '"WebSocket /api/ws/live?token=***" 401' in line]
    assert len(denied) == 3 and all(" INFO uvicorn.error: " in line for line in denied)
    pipeline = [line for line in lines if " backend.live.pipeline: " in line]
    assert len(pipeline) == 1 and " WARNING " in pipeline[0]
    assert "live pipeline: the cameras: v4l2:///dev/video9,/dev/video10: " in pipeline[0]
    runtime = [line for line in lines if " WARNING backend.runtime: " in line]
    assert sorted(line.split(": ", 2)[1] for line in runtime) == ["cameras", "controller"], runtime
