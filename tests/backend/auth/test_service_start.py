"""Rate limit, expiry, the first admin and the signing key across restarts: each on an app of its
own (real HTTP on 127.0.0.1), and a placeholder key refused by ``vergecal serve``."""

from __future__ import annotations

import datetime
import logging
import os
import re
import stat
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from backend.auth.secret import SECRET_FILE
from calib_store import audit
from calib_store.db import open_store
from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, add_user, login
from tests.backend.service_helpers import app_settings, running_app

VERGECAL = str(Path(sys.executable).with_name("vergecal"))


def _login(client: httpx.Client, name: str, password: str) -> httpx.Response:
    return client.post("/api/auth/login", json={"username": name, "password": password})


def test_five_failures_block_the_name_and_the_address_for_a_minute(tmp_path: Path) -> None:
    settings = app_settings(tmp_path, admin_password=ADMIN_PASSWORD)
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=10) as client:
        add_user(client, login(client, "admin", ADMIN_PASSWORD), "ann", "lab", "ann-password")
        for attempt in range(5):
            assert _login(client, "ann", f"guess-{attempt}").status_code == 401
        blocked = _login(client, "ann", "ann-password")  # even the right password, for now
        assert blocked.status_code == 429
        retry_after = int(blocked.headers["Retry-After"])
        assert 0 < retry_after <= 60
        assert f"{retry_after} s" in blocked.json()["detail"]
        # the address is blocked too: another name from 127.0.0.1 waits as well
        assert _login(client, "admin", ADMIN_PASSWORD).status_code == 429
    store = open_store(settings.data_dir)
    try:
        with store.sessions() as session:
            failed = audit.entries(session, action_prefix="auth.login_failed")
            assert len(failed) == 5  # refused attempts are not audited (a flood cannot fill it)
    finally:
        store.close()


def test_a_token_expires_after_its_lifetime(tmp_path: Path) -> None:
    settings = app_settings(tmp_path, admin_password=ADMIN_PASSWORD, token_ttl_s=1.0)
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=10) as client:
        response = _login(client, "admin", ADMIN_PASSWORD)
        headers = {"Authorization": "Bearer " + response.json()["access_token"]}
        expires_at = datetime.datetime.fromisoformat(response.json()["expires_at"])
        assert client.get("/api/auth/me", headers=headers).status_code == 200
        while datetime.datetime.now(datetime.UTC) <= expires_at:
            time.sleep(0.1)
        expired = client.get("/api/auth/me", headers=headers)
        assert expired.status_code == 401
        assert "expired" in expired.json()["detail"]


def test_the_first_admin_is_printed_once_and_tokens_survive_a_restart(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    settings = app_settings(tmp_path)
    caplog.set_level(logging.WARNING, logger="backend.auth.first_admin")
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=10) as client:
        lines = [r.getMessage() for r in caplog.records if "first admin" in r.getMessage()]
        assert len(lines) == 1
        found = re.fullmatch(
            r"first admin: user admin, password (\S+): change it \(shown once\)", lines[0]
        )
        assert found is not None
        headers = login(client, "admin", found.group(1))
    key_file = settings.data_dir / SECRET_FILE
    assert stat.S_IMODE(key_file.stat().st_mode) == 0o600
    caplog.clear()
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=10) as client:
        assert not [r for r in caplog.records if "first admin" in r.getMessage()]
        assert client.get("/api/auth/me", headers=headers).json()["name"] == "admin"
        assert _login(client, "admin", found.group(1)).status_code == 200


def test_the_admin_password_from_the_settings_is_not_printed(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.WARNING, logger="backend.auth.first_admin")
    settings = app_settings(tmp_path, admin_password=ADMIN_PASSWORD)
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=10) as client:
        assert ADMIN_PASSWORD not in caplog.text
        assert "VERGECAL_ADMIN_PASSWORD" in caplog.text
        login(client, "admin", ADMIN_PASSWORD)


@pytest.mark.parametrize("secret", ["changeme", "too-short-a-secret"])
def test_serve_refuses_a_placeholder_secret_in_one_line(tmp_path: Path, secret: str) -> None:
    env = {**os.environ, "VERGECAL_DATA_DIR": str(tmp_path / "var"), "VERGECAL_SECRET_KEY": secret}
    done = subprocess.run(
        [VERGECAL, "serve", "--port", "1"], env=env, capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 2
    assert "VERGECAL_SECRET_KEY" in done.stderr
    assert secret not in done.stderr + done.stdout
    assert len(done.stderr.strip().splitlines()) == 1
    assert "Traceback" not in done.stderr


def test_serve_refuses_a_damaged_key_file_in_one_line(tmp_path: Path) -> None:
    key_file = tmp_path / "var" / "secret_key"
    key_file.parent.mkdir()
    key_file.write_text("garbage", encoding="utf-8")
    key_file.chmod(0o600)
    env = {**os.environ, "VERGECAL_DATA_DIR": str(tmp_path / "var")}
    env.pop("VERGECAL_SECRET_KEY", None)
    done = subprocess.run(
        [VERGECAL, "serve", "--port", "1"], env=env, capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 2, done.stderr
    assert done.stderr.startswith("vergecal: error: token signing key: the key in ")
    assert "delete the file" in done.stderr and "garbage" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
