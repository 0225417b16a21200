"""Fixtures of the command tests: ``cli``, ``vergecal store`` on a SQLite store in tmp_path."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.backend.cli.store_cli import DATABASE_URL, Cli


@pytest.fixture
def cli(tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> Cli:
    """The CLI on a SQLite store in ``tmp_path/var`` (whatever the caller's environment says)."""
    monkeypatch.delenv(DATABASE_URL, raising=False)
    return Cli(tmp_path / "var", capsys)
