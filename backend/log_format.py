"""The service's log line: ISO 8601 time, level, logger, message (``vergecal serve``, job workers).

    2026-12-15T01:20:53.123+00:00 WARNING backend.runtime: cameras: v4l2://0,1: ...

The time is local with its UTC offset and milliseconds, so lines of a long dive can be put next
to the telemetry and the alarms. ``uvicorn_log_config`` is the ``log_config`` of ``vergecal
serve``: uvicorn's loggers and vergecal's own (``backend``, ``hw``, ``calib_store``) in this
format, at INFO (a job worker's lines reach the service's stderr in the same format).
"""

from __future__ import annotations

import datetime as dt
import logging
from typing import Any

LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"
"""The fields of a line; ``asctime`` is ISO 8601 (``IsoFormatter``)."""

APP_LOGGERS = ("backend", "hw", "calib_store")
"""vergecal's own loggers, sent to stderr at INFO by ``vergecal serve``."""


class IsoFormatter(logging.Formatter):
    """``LOG_FORMAT`` with the record's time as local ISO 8601 with milliseconds and offset."""

    def __init__(self, fmt: str = LOG_FORMAT, **kwargs: Any) -> None:
        super().__init__(fmt, **kwargs)

    def formatTime(self, record: logging.LogRecord, datefmt: str | None = None) -> str:  # noqa: N802
        """``2026-12-15T01:20:53.123+00:00`` (``datefmt`` is ignored)."""
        when = dt.datetime.fromtimestamp(record.created).astimezone()
        return when.isoformat(timespec="milliseconds")


def uvicorn_log_config(level: str = "INFO") -> dict[str, Any]:
    """A ``logging.config.dictConfig`` for uvicorn: its loggers and vergecal's, ISO lines.

    Access lines go to stdout (as uvicorn's default), everything else to stderr.
    """
    stderr = {"class": "logging.StreamHandler", "formatter": "iso", "stream": "ext://sys.stderr"}
    stdout = {"class": "logging.StreamHandler", "formatter": "iso", "stream": "ext://sys.stdout"}
    own = {"handlers": ["default"], "level": level, "propagate": False}
    return {
        "version": 1,
        "disable_existing_loggers": False,
        "formatters": {"iso": {"()": "backend.log_format.IsoFormatter"}},
        "handlers": {"default": stderr, "access": stdout},
        "loggers": {
            "uvicorn": {"handlers": ["default"], "level": level, "propagate": False},
            "uvicorn.error": {"level": level},
            "uvicorn.access": {"handlers": ["access"], "level": level, "propagate": False},
            **{name: dict(own) for name in APP_LOGGERS},
        },
    }
