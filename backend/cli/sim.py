"""``vergecal sim ...``: the simulated rig from the command line (thin shell over ``hw.sim``)."""

from __future__ import annotations

import argparse
from typing import Any


def add_parser(commands: Any) -> None:
    """Add ``sim`` and its sub-commands to the top-level sub-parser action ``commands``."""
    sim = commands.add_parser("sim", help="the simulated rig: render pairs with ground truth")
    actions = sim.add_subparsers(dest="sim_command", metavar="SIM_COMMAND")
    actions.required = True
    capture = actions.add_parser("capture", help="render a pairs folder plus truth.json")
    capture.add_argument("--out", required=True, help="output folder (created)")
    capture.add_argument("--rig", help="rig description JSON (defaults: the Mako G125C tank rig)")
    capture.add_argument("--target", choices=["chessboard", "scene", "pipes"], default="chessboard")
    capture.add_argument("--pairs", type=int, default=10, help="number of pairs (default 10)")
    capture.add_argument("--medium", choices=["air", "water"], default="air")
    capture.add_argument("--verge-steps", type=int, default=0, help="signed steps, < 0 converges")
    capture.add_argument("--seed", type=int, default=0)
    capture.add_argument("--json", action="store_true", help="print the result as one JSON object")
    capture.set_defaults(run=run_capture)


def run_capture(args: argparse.Namespace) -> int:
    """Render the requested pairs; implemented in ``hw.sim.capture``."""
    from backend.cli.errors import CliError

    raise CliError("sim capture is not built yet")
