"""Constants of the rig serial protocol that both ends share (see ``PROTOCOL.md``)."""

from __future__ import annotations

TEL_PERIOD_MS = 200
"""The controller sends a ``TEL`` line this often."""
WATCHDOG_MS = 2000
"""Host silence after which the controller stops the motors and enters ``WDOG``."""

AXES = ("L", "R")
STATES = ("IDLE", "MOVING", "WDOG", "SHUTDOWN")
NAK_REASONS = ("unknown", "args", "limit", "shutdown")
SHUTDOWN_WHY = ("host", "cpu", "ssd", "bat", "rh")

DEFAULT_LIMITS = (-8, 8)
"""Soft limits of each axis after reset, logical steps."""
LIMIT_BOUND = 64
"""``LIMIT`` values must lie within +-LIMIT_BOUND."""
INT_MIN, INT_MAX = -32768, 32767
"""Range of a numeric argument."""

SHUTDOWN_THRESHOLDS = (("cpu", 80.0), ("ssd", 70.0), ("bat", 55.0), ("rh", 75.0))
"""``TEL`` field and the reading (C or %) at or above which the controller shuts down."""
SHUTDOWN_READINGS = 3
"""Readings in a row past a threshold that trigger the shutdown."""

ALWAYS_ACCEPTED = ("STOP", "PING", "STATUS", "SHUTDOWN")
"""Commands still carried out in ``SHUTDOWN``."""
