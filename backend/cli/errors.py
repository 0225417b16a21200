"""Errors and the parser class shared by every ``vergecal`` sub-command."""

from __future__ import annotations

import argparse
from typing import NoReturn

EXIT_BAD_INPUT = 2


class CliError(Exception):
    """Bad input that the user can fix; reported as one line on stderr, exit code 2."""


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line with a pointer to ``--help``; exit 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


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
