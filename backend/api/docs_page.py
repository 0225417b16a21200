"""The interactive API reference at ``/docs``: Swagger UI served from the dashboard's own files.

FastAPI's default ``/docs`` page loads Swagger UI from a CDN (and ``/redoc`` ReDoc), so it is
blank on a rig computer without the internet. ``vite build`` copies Swagger UI (the npm package
``swagger-ui-dist``, pinned in ``frontend/package.json``) into ``frontend/dist/assets/swagger/``
(``frontend/scripts/copy-swagger.mjs``), served by the dashboard's ``/assets`` mount; this page
points at those files and nothing else. ReDoc is off (it has no offline copy here).
``/openapi.json`` stays the machine-readable reference.
"""

from __future__ import annotations

from fastapi import FastAPI
from fastapi.openapi.docs import get_swagger_ui_html, get_swagger_ui_oauth2_redirect_html
from fastapi.responses import HTMLResponse

from backend.config import Settings

SWAGGER_DIR = "assets/swagger"
"""Where the build puts Swagger UI, inside the dashboard folder (and below ``/`` in URLs)."""

OAUTH2_REDIRECT = "/docs/oauth2-redirect"

NOT_BUILT = """<!doctype html><html lang="en"><meta charset="utf-8">
<title>vergecal API: not built</title>
<body style="font: 1.2rem/1.5 system-ui, sans-serif; padding: 2rem"><h1>API reference</h1>
<p>Swagger UI is not in <code>{folder}</code>: run <code>make frontend</code> and reload this page.
The API's description is at <a href="/openapi.json">/openapi.json</a>.</p></body></html>
"""
"""The page at ``/docs`` while the dashboard (with its copy of Swagger UI) is not built (503)."""


def add_docs_page(app: FastAPI, settings: Settings) -> None:
    """Add ``/docs`` (and its OAuth2 redirect) to ``app``, made with ``docs_url=None``."""
    folder = settings.frontend_dir / SWAGGER_DIR

    @app.get("/docs", include_in_schema=False)
    def swagger_ui() -> HTMLResponse:
        if not (folder / "swagger-ui-bundle.js").is_file():
            return HTMLResponse(NOT_BUILT.format(folder=folder), status_code=503)
        return get_swagger_ui_html(
            openapi_url=app.openapi_url or "/openapi.json",
            title=f"{app.title} - API",
            swagger_js_url=f"/{SWAGGER_DIR}/swagger-ui-bundle.js",
            swagger_css_url=f"/{SWAGGER_DIR}/swagger-ui.css",
            swagger_favicon_url=f"/{SWAGGER_DIR}/favicon-32x32.png",
            oauth2_redirect_url=OAUTH2_REDIRECT,
            swagger_ui_parameters={"validatorUrl": None},  # never ask validator.swagger.io
        )

    @app.get(OAUTH2_REDIRECT, include_in_schema=False)
    def swagger_ui_redirect() -> HTMLResponse:
        return get_swagger_ui_oauth2_redirect_html()
