"""The ``vergecal`` command: argument parsing and dispatch to thin sub-command modules.

Heavy libraries (numpy, OpenCV, open3d) are imported inside the sub-command runners, never at module
level here, so ``vergecal --help`` and argument errors answer at once.

Every sub-command reports bad input as one line on stderr (``vergecal: error: ...``) and exits 2;
see ``CliError``.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence

from backend.cli import calibrate, measure, rig, sensitivity, serve, sim, store
from backend.cli.errors import EXIT_BAD_INPUT, CliError, OneLineParser

Runner = Callable[[argparse.Namespace], int]


def build_parser() -> OneLineParser:
    """The full parser tree; each sub-command module adds its own parsers and sets ``run``."""
    parser = OneLineParser(
        prog="vergecal",
        description="Calibration and monitoring for an underwater stereo rig with verging cameras.",
    )
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    commands.required = True
    serve.add_parser(commands)
    sim.add_parser(commands)
    rig.add_parser(commands)
    measure.add_parser(commands)
    calibrate.add_parser(commands)
    sensitivity.add_parser(commands)
    store.add_parser(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``vergecal`` console script; returns the process exit code."""
    # OpenCV's own log lines (a corrupt image, a codec warning) would break the one-line errors;
    # read by OpenCV when it is first imported, which happens after this
    os.environ.setdefault("OPENCV_LOG_LEVEL", "OFF")
    args = build_parser().parse_args(argv)
    run: Runner = args.run
    try:
        return run(args)
    except CliError as exc:
        print(f"vergecal: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # the reader went away (``vergecal ... | head``): say nothing more, as other tools do
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
