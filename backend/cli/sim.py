"""``vergecal sim ...``: the simulated rig from the command line (thin shell over ``hw.sim``)."""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

from backend.cli.errors import CliError, board_size

MAX_VERGE_DEG = 90.0  # the mount turns a camera at most a quarter turn either way


def add_parser(commands: Any) -> None:
    """Add ``sim`` and its sub-commands to the top-level sub-parser action ``commands``."""
    sim = commands.add_parser("sim", help="the simulated rig: render pairs with ground truth")
    actions = sim.add_subparsers(dest="sim_command", metavar="SIM_COMMAND")
    actions.required = True
    capture = actions.add_parser("capture", help="render a pairs folder plus truth.json")
    capture.add_argument("--out", required=True, help="output folder (created)")
    capture.add_argument("--rig", help="rig description JSON (defaults: the Mako G125C tank rig)")
    capture.add_argument(
        "--target",
        choices=["chessboard", "scene", "pipes", "spot"],
        default="chessboard",
        help="what the cameras see: a chessboard at random poses, the tank scene, pipes on a "
        "seabed (with masks/), a ball in the empty tank (pair 0001 is the empty tank: the "
        "background of calibrate curve) (default chessboard)",
    )
    capture.add_argument("--pairs", type=int, default=10, help="number of pairs (default 10)")
    capture.add_argument(
        "--medium",
        choices=["air", "water"],
        default="air",
        help="air, or water behind the flat ports (default air)",
    )
    capture.add_argument(
        "--verge-steps",
        type=int,
        default=0,
        help="signed steps of both cameras, < 0 converges (default 0)",
    )
    capture.add_argument("--seed", type=int, default=0, help="session seed, >= 0 (default 0)")
    capture.add_argument(
        "--board", default="9x6", help="chessboard inner corners COLSxROWS (default 9x6)"
    )
    capture.add_argument(
        "--square", type=float, default=0.034, help="chessboard square, metres (default 0.034)"
    )
    capture.add_argument("--json", action="store_true", help="print the result as one JSON object")
    capture.set_defaults(run=run_capture)


def run_capture(args: argparse.Namespace) -> int:
    """Render the requested pairs with ``hw.sim.capture`` and report where they went."""
    if args.pairs < 1:
        raise CliError(f"--pairs must be at least 1, got {args.pairs}")
    if args.seed < 0:
        raise CliError(f"--seed must be a non-negative integer, got {args.seed}")
    if not 0.001 <= args.square <= 1.0:
        raise CliError(f"--square must be a length in metres within 0.001..1, got {args.square}")
    cols, rows = board_size(args.board)

    from hw.sim import Board, RigError, capture, load_rig

    try:
        rig = load_rig(args.rig)
    except RigError as exc:
        raise CliError(str(exc)) from exc
    limit = math.floor(MAX_VERGE_DEG / rig.deg_per_step + 1e-9)
    if abs(args.verge_steps) > limit:
        raise CliError(
            f"--verge-steps must be within -{limit}..{limit} ({rig.deg_per_step:g} degrees per "
            f"step, at most {MAX_VERGE_DEG:g} degrees), got {args.verge_steps}"
        )
    try:
        truth = capture(
            args.out,
            rig=rig,
            target=args.target,
            pairs=args.pairs,
            medium=args.medium,
            verge_steps=args.verge_steps,
            seed=args.seed,
            board=Board(cols=cols, rows=rows, square_m=args.square, margin_m=args.square),
        )
    except ValueError as exc:  # SimError, RigError, and anything else the simulator refuses
        raise CliError(" ".join(str(exc).split())) from exc
    except OSError as exc:
        raise CliError(f"cannot write to {args.out}: {exc.strerror or exc}") from exc
    summary = {
        "out": args.out,
        "truth": f"{args.out.rstrip('/')}/truth.json",
        "target": args.target,
        "medium": args.medium,
        "verge_steps": args.verge_steps,
        "pairs": len(truth["views"]),
        "image_size": truth["left"]["image_size"],
        "baseline_m": truth["baseline_m"],
        "views": [view["name"] for view in truth["views"]],
    }
    if args.json:
        print(json.dumps(summary))
    else:
        print(
            f"wrote {summary['pairs']} {args.target} pairs ({args.medium}, verge steps "
            f"{args.verge_steps}) and truth.json to {args.out}"
        )
    return 0
