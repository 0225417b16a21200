"""Provenance shared by the CLI and the service: which code computed a result.

Both layers record it with every calibration they store or write (``code_version`` in a
version's row and in a document's ``provenance``), so a result can be traced to its code.
"""

from __future__ import annotations

import subprocess
from importlib import metadata
from pathlib import Path


def code_version() -> str:
    """The installed vergecal version plus the git commit of the checkout, if there is one."""
    try:
        version = metadata.version("vergecal")
    except metadata.PackageNotFoundError:
        version = "unknown"
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return version
    return f"{version}+g{commit}"
