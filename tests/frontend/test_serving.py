"""How the backend serves the built dashboard: index.html at /, the assets open, 503 unbuilt."""

from __future__ import annotations

from pathlib import Path

import httpx

from tests.backend.service_helpers import app_settings, running_app


def test_the_built_files_are_served_without_a_token(tmp_path: Path) -> None:
    dist = tmp_path / "dist"
    (dist / "assets").mkdir(parents=True)
    (dist / "index.html").write_text('<script src="/assets/app-1.js"></script>')
    (dist / "assets" / "app-1.js").write_text("console.log(1)")
    settings = app_settings(tmp_path, frontend_dir=dist, live=False)
    with running_app(settings) as base:
        page = httpx.get(base + "/")
        assert page.status_code == 200 and "/assets/app-1.js" in page.text
        assert page.headers["cache-control"] == "no-cache"
        script = httpx.get(base + "/assets/app-1.js")
        assert script.status_code == 200 and script.text == "console.log(1)"
        assert httpx.get(base + "/assets/missing.js").status_code == 404
        assert httpx.get(base + "/api/auth/me").status_code == 401  # the API still wants a token


def test_an_unbuilt_dashboard_is_a_503_page_saying_make_frontend(tmp_path: Path) -> None:
    settings = app_settings(tmp_path, frontend_dir=tmp_path / "no-dist", live=False)
    with running_app(settings) as base:
        page = httpx.get(base + "/")
        assert page.status_code == 503
        assert "text/html" in page.headers["content-type"]
        assert "make frontend" in page.text and "no-dist" in page.text
        assert httpx.get(base + "/assets/app-1.js").status_code == 404  # not a 500
