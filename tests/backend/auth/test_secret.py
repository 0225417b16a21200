"""The signing key: a 0600 file kept across starts, or a configured key that is no placeholder."""

from __future__ import annotations

import stat
from pathlib import Path

import pytest
from pydantic import ValidationError

from backend.auth.secret import SECRET_FILE, SecretError, check_secret, signing_key
from backend.config import Settings


def test_a_generated_key_is_written_once_with_mode_0600(tmp_path: Path) -> None:
    data = tmp_path / "var"
    key = signing_key(None, data)
    path = data / SECRET_FILE
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert len(key) == 64
    assert signing_key(None, data) == key
    assert [p.name for p in data.iterdir()] == [SECRET_FILE]  # no temporary file left


def test_a_key_file_readable_by_others_is_tightened(tmp_path: Path) -> None:
    signing_key(None, tmp_path)
    (tmp_path / SECRET_FILE).chmod(0o644)
    signing_key(None, tmp_path)
    assert stat.S_IMODE((tmp_path / SECRET_FILE).stat().st_mode) == 0o600


def test_a_broken_key_file_is_refused_with_what_to_do(tmp_path: Path) -> None:
    (tmp_path / SECRET_FILE).write_text("short\n")
    (tmp_path / SECRET_FILE).chmod(0o600)
    with pytest.raises(SecretError, match="delete the file"):
        signing_key(None, tmp_path)


def test_a_configured_key_wins_over_the_file(tmp_path: Path) -> None:
    assert signing_key("s" * 40, tmp_path) == b"s" * 40
    assert not (tmp_path / SECRET_FILE).exists()


@pytest.mark.parametrize("value", ["changeme", "CHANGEME", "secret", " password ", "x" * 31])
def test_placeholders_and_short_keys_are_refused(value: str) -> None:
    with pytest.raises(SecretError):
        check_secret(value)


def test_the_settings_refuse_a_placeholder_key() -> None:
    with pytest.raises(ValidationError, match="placeholder"):
        Settings(secret_key="changeme")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="32 bytes"):
        Settings(secret_key="a-short-one")  # type: ignore[arg-type]
    assert Settings(secret_key="k" * 32).secret_key is not None  # type: ignore[arg-type]
