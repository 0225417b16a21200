"""Shared by the ``vergecal store`` tests: the command run in-process on one data directory."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from backend.cli.main import main

DATABASE_URL = "VERGECAL_DATABASE_URL"


class Cli:
    """Runs ``vergecal store ...`` in-process on one data directory; returns (code, out, err)."""

    def __init__(self, data_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
        self.data_dir = data_dir
        self.capsys = capsys

    def run(self, *argv: str) -> tuple[int, str, str]:
        try:
            code = main(["store", *argv, "--data-dir", str(self.data_dir)])
        except SystemExit as exc:  # argparse's own errors
            code = int(exc.code or 0)
        captured = self.capsys.readouterr()
        return code, captured.out, captured.err

    def ok(self, *argv: str) -> str:
        """The stdout of a command that must succeed."""
        code, out, err = self.run(*argv)
        assert code == 0, err
        return out

    def json(self, *argv: str) -> Any:
        """The ``--json`` result of a command that must succeed."""
        return json.loads(self.ok(*argv, "--json"))

    def fails(self, *argv: str) -> str:
        """The one stderr line of a command that must fail with exit 2 and print nothing else."""
        code, out, err = self.run(*argv)
        assert (code, out) == (2, ""), (code, out, err)
        assert err.startswith("vergecal") and "error: " in err and err.count("\n") == 1, err
        return err
