"""Errors and the parser class shared by every ``vergecal`` sub-command."""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from typing import NoReturn

EXIT_BAD_INPUT = 2


class CliError(Exception):
    """Bad input that the user can fix; reported as one line on stderr, exit code 2."""


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line with a pointer to ``--help``; exit 2.

    Unrecognised arguments are refused by the sub-command that got them, so the pointer is to
    its own help (``vergecal store gc --bogus``: ``see vergecal store gc --help``); argparse
    would pass them up and refuse them with the top-level parser's ``vergecal --help``.
    """

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    def parse_known_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> tuple[argparse.Namespace, list[str]]:
        """``ArgumentParser.parse_known_args``, refusing what this parser does not know."""
        parsed, extras = super().parse_known_args(args, namespace)
        if extras:
            self.error(f"unrecognized arguments: {' '.join(extras)}")
        return parsed, extras


def board_size(text: str) -> tuple[int, int]:
    """``--board COLSxROWS`` (inner corners, as OpenCV counts them) as (cols, rows).

    Raises:
        CliError: not of that form, or fewer than 2x2 corners.
    """
    try:
        cols, rows = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise CliError(f"--board must be COLSxROWS inner corners, e.g. 9x6, got {text!r}") from None
    if cols < 2 or rows < 2:
        raise CliError(f"--board needs at least 2x2 inner corners, got {text!r}")
    return cols, rows


MAX_SQUARE = 10.0
"""Largest ``--square`` accepted, in the unit of the board (metres, or 1.0 for unit squares)."""

MAX_SUBPIX_WINDOW = 50
"""Largest cornerSubPix half window, pixels (beyond it the refinement mixes neighbouring corners
and OpenCV rejects windows larger than the image)."""


def square_size(value: float) -> float:
    """``--square``: a finite positive length of at most ``MAX_SQUARE``.

    Raises:
        CliError: zero, negative, NaN, infinite or absurdly large.
    """
    if not (math.isfinite(value) and 0.0 < value <= MAX_SQUARE):
        raise CliError(
            f"--square must be a positive length in metres (at most {MAX_SQUARE:g}), got {value}"
        )
    return value


def subpix_window(value: int) -> int:
    """``--window``: the cornerSubPix half window, 1 to ``MAX_SUBPIX_WINDOW`` pixels.

    Raises:
        CliError: out of that range.
    """
    if not 1 <= value <= MAX_SUBPIX_WINDOW:
        raise CliError(f"--window must be 1 to {MAX_SUBPIX_WINDOW} pixels, got {value}")
    return value
