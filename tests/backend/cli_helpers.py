"""Helpers of the tests that run the installed ``vergecal`` command."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

VERGECAL = Path(sys.executable).with_name("vergecal")
"""The installed console script beside this interpreter (the project's virtual environment)."""


def run_vergecal(*argv: str | Path) -> subprocess.CompletedProcess[str]:
    """Run ``vergecal ARGV...`` and capture its output (text); a failing exit status is returned."""
    return subprocess.run(
        [str(VERGECAL), *map(str, argv)], capture_output=True, text=True, check=False
    )


def assert_one_line_error(done: subprocess.CompletedProcess[str], match: str) -> None:
    """Exit status 2, nothing on stdout and one stderr line from vergecal (no traceback) that
    contains ``match``."""
    assert done.returncode == 2, (done.stdout, done.stderr)
    assert done.stdout == ""
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert lines[0].startswith("vergecal"), lines[0]
    assert match in lines[0], lines[0]
