"""What the calibration commands write: provenance, atomic files, ``--out`` / ``--json``."""

from __future__ import annotations

import argparse
import datetime
import json
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

from backend.cli.errors import CliError
from backend.provenance import code_version


def run_record() -> dict[str, Any]:
    """Provenance shared by every result: code version, argv, time (UTC ISO 8601)."""
    return {
        "code_version": code_version(),
        "argv": ["vergecal", *sys.argv[1:]],
        "created_at": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` via a temporary file in the same folder and a rename."""
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise CliError(f"cannot write {path}: {exc.strerror or exc}") from exc
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as stream:
            stream.write(text)
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise CliError(f"cannot write {path}: {exc.strerror or exc}") from exc


def emit(args: argparse.Namespace, text: str, data: dict[str, Any]) -> bool:
    """Write ``text`` to ``--out`` atomically; print ``data`` with ``--json``, else return True."""
    if args.out:
        write_atomic(Path(args.out), text + "\n")
    if args.json:
        print(json.dumps(data, allow_nan=False))
        return False
    return True
