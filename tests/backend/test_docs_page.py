"""``/docs`` works without the internet: Swagger UI from the dashboard's own files, no CDN."""

from __future__ import annotations

import re
from pathlib import Path

import httpx

from backend.config import FRONTEND_DIR
from tests.backend.service_helpers import app_settings, running_app

REFERENCE = re.compile(r"""(?:src|href)\s*=\s*["']([^"']+)["']|url:\s*["']([^"']+)["']""")
"""The URLs a page loads: src=, href= and Swagger UI's ``url: '...'``."""


def references(page: str) -> list[str]:
    return [a or b for a, b in REFERENCE.findall(page)]


def test_docs_loads_only_local_files_and_they_answer(tmp_path: Path) -> None:
    assert (FRONTEND_DIR / "assets" / "swagger" / "swagger-ui-bundle.js").is_file(), (
        "make frontend builds the dashboard with its copy of Swagger UI"
    )
    settings = app_settings(tmp_path, live=False, viewer=False)
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=30) as client:
        page = client.get("/docs")
        assert page.status_code == 200 and "swagger-ui" in page.text
        urls = references(page.text)
        assert {"/assets/swagger/swagger-ui-bundle.js", "/assets/swagger/swagger-ui.css"} <= set(
            urls
        )
        assert "/openapi.json" in urls
        assert not [url for url in urls if "//" in url], urls  # no other host
        assert not re.search(r"https?://", page.text), "the page names an external host"
        for url in urls:
            assert client.get(url).status_code == 200, url  # without a token, as a browser
        assert client.get("/docs/oauth2-redirect").status_code == 200
        assert client.get("/redoc").status_code == 404  # off: it has no offline copy


def test_docs_without_a_built_dashboard_points_to_openapi_json(tmp_path: Path) -> None:
    settings = app_settings(tmp_path, live=False, viewer=False, frontend_dir=tmp_path / "none")
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=30) as client:
        page = client.get("/docs")
        assert page.status_code == 503 and "make frontend" in page.text
        assert references(page.text) == ["/openapi.json"]
