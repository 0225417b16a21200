"""The application in-process on a real port: the store is opened and closed with it."""

from __future__ import annotations

from pathlib import Path

import httpx

from calib_store.db import DB_FILE
from tests.backend.service_helpers import app_settings, running_app


def test_the_app_opens_the_store_and_serves_health(tmp_path: Path) -> None:
    settings = app_settings(tmp_path)
    with running_app(settings) as base:
        response = httpx.get(base + "/api/health", timeout=10)
        assert response.status_code == 200
        assert set(response.json()["parts"]) == {"cameras", "controller"}
        assert (settings.data_dir / DB_FILE).is_file()
