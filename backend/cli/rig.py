"""``vergecal rig ...``: drive the steppers and read the canister telemetry over the serial line.

A thin shell over ``hw.serial``: ``rig simulate`` serves the firmware simulator on a pseudo-terminal
and prints its device path; ``rig --port URL <action>`` talks to a real controller (or to that
simulator) through ``SerialLink``. Moves wait until the motors are at rest unless ``--no-wait`` (the
controller's watchdog stops them 2 s after this command exits anyway).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import TYPE_CHECKING, Any

from backend.cli.errors import CliError

if TYPE_CHECKING:
    from hw.serial import SerialLink, StepperController, TelemetrySample

_BOOT_S = 3.0
"""Wait this long for the controller's first line after opening its port, seconds."""

_MOVES = {
    "move": "relative move of one axis",
    "goto": "absolute move of one axis",
    "verge": "add N to both axes (N < 0 converges)",
    "home": "both axes to 0",
    "stop": "stop both axes (the step begun is finished, then they hold)",
    "shutdown": "stop the motors and latch SHUTDOWN (pulls the power-off line)",
    "limits": "set the soft limits of one axis",
}


def add_parser(commands: Any) -> None:
    """Add ``rig`` and its sub-commands to the top-level sub-parser action ``commands``."""
    rig = commands.add_parser("rig", help="steppers and canister telemetry over the serial line")
    rig.add_argument("--port", help="device path, serial:///dev/ttyUSB0?baud=N, or a pyserial URL")
    actions = rig.add_subparsers(dest="rig_command", metavar="RIG_COMMAND")
    actions.required = True

    simulate = actions.add_parser("simulate", help="serve the firmware simulator on a pty")
    simulate.add_argument("--link", help="keep a symlink to the pty here (a stable device name)")
    simulate.add_argument("--seed", type=int, default=0)
    simulate.add_argument("--medium", choices=["water", "air"], default="water")
    simulate.add_argument("--load", type=float, default=0.0, help="compute load 0..1 (heats it)")
    simulate.add_argument(
        "--time-scale", type=float, default=1.0, help="physics time per second (default 1)"
    )
    simulate.add_argument(
        "--leak",
        type=float,
        default=0.0,
        metavar="PCT_PER_MIN",
        help="start a slow leak: humidity rises by this many %%RH per minute (default none)",
    )
    simulate.set_defaults(run=run_simulate)

    def action(name: str, help_: str) -> argparse.ArgumentParser:
        parser: argparse.ArgumentParser = actions.add_parser(name, help=help_)
        parser.add_argument("--port", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
        parser.add_argument("--json", action="store_true", help="print one JSON object")
        return parser

    status = action("status", "positions, targets, limits, state")
    status.set_defaults(run=run_action)
    for name, help_ in _MOVES.items():
        parser = action(name, help_)
        if name in ("move", "goto", "limits"):
            parser.add_argument("axis", choices=["L", "R"], help="L (left camera) or R (right)")
        if name in ("move", "verge"):
            parser.add_argument("steps", type=int, help="signed logical steps")
        if name == "goto":
            parser.add_argument("position", type=int, help="signed logical steps")
        if name == "limits":
            parser.add_argument("min", type=int, help="lowest position, <= 0")
            parser.add_argument("max", type=int, help="highest position, >= 0")
        if name not in ("stop", "shutdown", "limits"):
            parser.add_argument("--no-wait", action="store_true", help="do not wait for the move")
            parser.add_argument("--timeout", type=float, default=30.0, help="seconds (default 30)")
        parser.set_defaults(run=run_action)
    telemetry = action("telemetry", "print canister telemetry samples")
    telemetry.add_argument("--count", type=int, default=5, help="samples (default 5; 0: forever)")
    telemetry.set_defaults(run=run_telemetry)


def run_simulate(args: argparse.Namespace) -> int:
    """Serve a ``FirmwareSim`` on a pty until Ctrl-C (or SIGTERM); the device path is the first
    stdout line."""
    import signal
    import threading

    from hw.serial import FirmwareSim, PtyServer

    if not 0.0 <= args.load <= 1.0:
        raise CliError(f"--load must be within 0..1, not {args.load}")
    if args.time_scale <= 0:
        raise CliError("--time-scale must be positive")
    if args.leak < 0:
        raise CliError(f"--leak must be >= 0 %RH per minute, not {args.leak}")
    sim = FirmwareSim(seed=args.seed, medium=args.medium, time_scale=args.time_scale)
    sim.load = args.load
    if args.leak > 0:
        sim.start_leak(args.leak)
    server = PtyServer(sim, link_path=args.link)
    try:
        server.start()
    except OSError as exc:
        raise CliError(f"cannot serve the simulator: {exc}") from exc
    stopped = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):  # SIGINT too: it may be ignored when inherited
        signal.signal(signum, lambda *_: stopped.set())
    try:
        print(server.device_path, flush=True)
        print("firmware simulator running (Ctrl-C stops it)", file=sys.stderr, flush=True)
        while not stopped.wait(0.2):
            pass
    finally:
        server.close()
    return 0


def _open_link(args: argparse.Namespace) -> SerialLink:
    from hw.serial import LinkDown, SerialLink

    if not args.port:
        raise CliError("rig: give the controller's port with --port (see vergecal rig --help)")
    try:
        link = SerialLink(args.port)
        link.start()
    except (LinkDown, ValueError) as exc:
        raise CliError(str(exc)) from exc
    if not link.wait_heard(_BOOT_S):  # a Nano resets when its port opens
        link.close()
        raise CliError(f"nothing from {args.port} for {_BOOT_S:g} s: is the rig controller there?")
    return link


def run_action(args: argparse.Namespace) -> int:
    """Send one stepper command (or STATUS), wait for the motors, print the status."""
    from hw.serial import CommandRejected, LinkError, StepperController

    link = _open_link(args)
    try:
        rig = StepperController(link)
        name = args.rig_command
        try:
            _send(rig, name, args)
            if not getattr(args, "no_wait", True) and not rig.wait_idle(args.timeout):
                raise CliError(f"the move did not end within {args.timeout:g} s")
            status = rig.status()
        except CommandRejected as exc:
            raise CliError(f"the rig refused {name}: {exc.reason}") from exc
        except LinkError as exc:
            raise CliError(f"{name}: {exc}") from exc
    finally:
        link.close()
    if args.json:
        print(json.dumps({"command": name, **status.as_dict()}))
    else:
        (lmin, lmax), (rmin, rmax) = status.limits
        print(
            f"positions L={status.positions[0]} R={status.positions[1]}  "
            f"targets L={status.targets[0]} R={status.targets[1]}  "
            f"limits L {lmin}..{lmax} R {rmin}..{rmax}  state {status.state}  "
            f"bad lines {status.bad_lines}"
        )
    return 0


def _send(rig: StepperController, name: str, args: argparse.Namespace) -> None:
    if name == "move":
        rig.move(args.axis, args.steps)
    elif name == "goto":
        rig.goto(args.axis, args.position)
    elif name == "verge":
        rig.verge(args.steps)
    elif name == "limits":
        rig.set_limits(args.axis, args.min, args.max)
    elif name in ("home", "stop", "shutdown"):
        getattr(rig, name)()


def run_telemetry(args: argparse.Namespace) -> int:
    """Print ``--count`` telemetry samples as they arrive (or one JSON object with all of them)."""
    from hw.serial import TelemetryReader

    if args.count < 0 or (args.json and args.count == 0):
        raise CliError("--count must be positive (0, forever, only without --json)")
    link = _open_link(args)
    samples: list[TelemetrySample] = []
    try:
        reader = TelemetryReader(link)
        while args.count == 0 or len(samples) < args.count:
            new = reader.wait_samples(1, 2.0)
            if not new:
                raise CliError(f"no telemetry from {args.port} for 2 s")
            samples += new
            if not args.json:
                print(_describe(new[0]), flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        link.close()
    if args.json:
        print(json.dumps({"samples": [s.as_dict() for s in samples]}))
    return 0


def _describe(s: TelemetrySample) -> str:
    def num(value: float, decimals: int) -> str:
        return "nan" if math.isnan(value) else f"{value:.{decimals}f}"

    return (
        f"t={s.t_ms / 1000:.1f}s cpu={num(s.cpu_c, 1)}C ssd={num(s.ssd_c, 1)}C "
        f"bat={num(s.bat_c, 1)}C air={num(s.air_c, 0)}C rh={num(s.rh_pct, 0)}% "
        f"v={num(s.supply_v, 2)}V steps={s.steps[0]},{s.steps[1]} "
        f"targets={s.targets[0]},{s.targets[1]} {s.state} bad={s.bad_lines}"
    )
