"""``/docs`` in a real browser: Swagger UI renders the API from local files, no other host."""

from __future__ import annotations

from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import pytest

from tests.backend.service_helpers import app_settings, running_app

pytestmark = pytest.mark.slow


def test_docs_renders_offline(tmp_path: Path, browser: Any) -> None:
    settings = app_settings(tmp_path, live=False, viewer=False)
    with running_app(settings) as base:
        page = browser.new_page()
        hosts: set[str] = set()
        page.on("request", lambda request: hosts.add(urlsplit(request.url).netloc))
        page.goto(base + "/docs")
        page.wait_for_selector(".opblock-summary-path", timeout=30_000)  # an operation listed
        paths = page.locator(".opblock-summary-path").all_inner_texts()
        assert any("/api/health" in p for p in paths), paths
        assert hosts == {urlsplit(base).netloc}, hosts  # nothing from another host
