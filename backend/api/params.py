"""Request parameter types shared by the routes: database ids and chessboard sizes."""

from __future__ import annotations

import re
from typing import Annotated

from pydantic import AfterValidator, Field

MAX_ID = 2**31 - 1
"""The largest id a path or query parameter accepts (a 32-bit integer column)."""

BOARD = re.compile(r"^([1-9][0-9]?)x([1-9][0-9]?)$")


def check_board(value: str) -> str:
    """``COLSxROWS`` inner corners, each 2-99 (``ValueError`` otherwise)."""
    match = BOARD.match(value)
    if not match or int(match.group(1)) < 2 or int(match.group(2)) < 2:
        raise ValueError("board must be inner corners COLSxROWS, each 2-99, e.g. 9x6")
    return value


BoardText = Annotated[str, AfterValidator(check_board), Field(examples=["9x6"])]
"""A chessboard as inner corners ``COLSxROWS`` (OpenCV's count), e.g. ``"9x6"``."""
