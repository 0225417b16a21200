"""Host drivers of the rig's serial line, and the controller firmware simulated on a pty.

``SerialLink`` (``link.py``) owns the port; ``StepperController`` (``stepper.py``) and
``TelemetryReader`` (``telemetry.py``) sit on it. ``FirmwareSim`` (``firmware_sim.py``) is the
controller's protocol, motion and canister physics as a pure class; ``PtyServer``
(``pty_server.py``) serves it on a pseudo-terminal. See ``docs/serial.md``.
"""

import sys

from hw.serial.errors import CommandRejected, LinkDown, LinkError, LinkTimeout
from hw.serial.firmware_sim import FirmwareSim
from hw.serial.link import Gap, LinkStats, SerialLink
from hw.serial.sim_motion import MotionConfig
from hw.serial.stepper import RigStatus, StepperController
from hw.serial.telemetry import TelemetryReader, TelemetrySample

if sys.platform != "win32":  # the pty server needs POSIX ptys; the drivers work everywhere
    from hw.serial.pty_server import PtyServer, serve_sim, simulated_link

__all__ = [
    "CommandRejected",
    "FirmwareSim",
    "Gap",
    "LinkDown",
    "LinkError",
    "LinkStats",
    "LinkTimeout",
    "MotionConfig",
    "PtyServer",
    "RigStatus",
    "SerialLink",
    "StepperController",
    "TelemetryReader",
    "TelemetrySample",
    "serve_sim",
    "simulated_link",
]
