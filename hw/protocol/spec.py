"""Constants of the rig serial protocol that both ends share (see ``PROTOCOL.md``)."""

from __future__ import annotations

TEL_PERIOD_MS = 200
"""The controller sends a ``TEL`` line this often."""
WATCHDOG_MS = 2000
"""Host silence after which the controller stops the motors and enters ``WDOG``."""
AIR_FIRST_MS = 1000
"""The controller starts its first DHT11 reading this long after reset (the sensor's power-up)."""
AIR_START_MS = 20
"""A DHT11 reading is taken this long after its start signal."""
AIR_PERIOD_MS = 2000
"""The controller reads the DHT11 (``air``, ``rh``) this often: readings at
``AIR_FIRST_MS + AIR_START_MS + k * AIR_PERIOD_MS`` after reset."""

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
"""Readings in a row past a threshold that trigger the shutdown: the LM35s are read with every
``TEL``, the humidity with every DHT11 reading, and each value is compared as ``TEL`` prints it."""

ALWAYS_ACCEPTED = ("STOP", "PING", "STATUS", "SHUTDOWN")
"""Commands still carried out in ``SHUTDOWN``."""
