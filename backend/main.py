"""The FastAPI application: routes, the rig runtime's life cycle, and the dashboard page."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.responses import FileResponse

from backend.api.routes import health, rig
from backend.config import Settings
from backend.runtime import RigRuntime


def create_app(settings: Settings) -> FastAPI:
    """The service for ``settings``; the rig starts when the app does and stops with it."""

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        runtime = RigRuntime(settings)
        runtime.start()
        app.state.runtime = runtime
        try:
            yield
        finally:
            runtime.stop()

    app = FastAPI(title="vergecal", version="0.1.0", lifespan=lifespan)
    app.include_router(health.router)
    app.include_router(rig.router)

    @app.get("/", include_in_schema=False)
    def dashboard() -> FileResponse:
        return FileResponse(settings.frontend_dir / "index.html")

    return app
