"""The project's own JSON document: lossless, pretty (a list of numbers on a line), stable order.

The key order is the one ``normalize_calibration`` gives (core fields first, the rest sorted), so
the same document always gives the same bytes, and export -> import -> export is byte-identical.
Floats are written with ``repr`` (17 significant digits at most) and come back exactly.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from calib_store.calibration import normalize_calibration
from calib_store.formats.common import FormatError, about, read_text, write_text_atomic

INDENT = "  "


def to_text(doc: dict[str, Any]) -> str:
    """The JSON text of a normalised document, ending with a newline."""
    return _dumps(doc, 0) + "\n"


def export(doc: dict[str, Any], path: Path) -> None:
    """Write the document to ``path`` (atomically)."""
    write_text_atomic(path, to_text(doc))


def sniff(text: str) -> bool:
    """Whether the text looks like a JSON object."""
    return text.lstrip().startswith("{")


def load(path: Path) -> dict[str, Any]:
    """Read, validate and normalise a calibration JSON file.

    Raises:
        FormatError: naming the file and the field (or the line and column of a syntax error).
    """
    text = read_text(path)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FormatError(
            f"{path}: not valid JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}"
        ) from None
    with about(path):
        return normalize_calibration(data)


def _dumps(value: Any, depth: int) -> str:
    """JSON with an indent of two; a list of scalars on one line."""
    if isinstance(value, dict) and value:
        pad = INDENT * (depth + 1)
        items = [f"{pad}{json.dumps(str(k))}: {_dumps(v, depth + 1)}" for k, v in value.items()]
        return "{\n" + ",\n".join(items) + "\n" + INDENT * depth + "}"
    if isinstance(value, list) and value and not _flat(value):
        pad = INDENT * (depth + 1)
        items = [f"{pad}{_dumps(v, depth + 1)}" for v in value]
        return "[\n" + ",\n".join(items) + "\n" + INDENT * depth + "]"
    return json.dumps(value)


def _flat(value: list[Any]) -> bool:
    """A list of scalars (a matrix gets one row per line)."""
    return not any(isinstance(v, dict | list) for v in value)
