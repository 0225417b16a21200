"""The FastAPI application: routes, the life cycle of the store and the rig, the dashboard page.

The lifespan opens the calibration store (``app.state.store``, migrated to head) and starts the
rig runtime (``app.state.runtime``); routes reach them through ``backend.api.deps``.
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, HTMLResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException

from backend.api.docs_page import add_docs_page
from backend.api.errors import http_error_handler, validation_error_handler
from backend.api.routes import (
    alarms,
    auth,
    capture,
    datasets,
    dives,
    health,
    jobs,
    live,
    preview,
    rig,
    sim,
    telemetry,
    users,
    versions,
)
from backend.auth.middleware import AuthMiddleware
from backend.auth.startup import start_auth
from backend.capture.session import CaptureSessions
from backend.config import Settings
from backend.jobs.runner import JobRunner
from backend.live.service import start_pipeline
from backend.live.stream import LiveStream
from backend.monitor.rules import load_rules
from backend.monitor.service import Monitor
from backend.rig.service import RigService
from backend.runtime import RigRuntime
from backend.viz.service import start_viewer
from calib_store.db import open_store

NOT_BUILT = """<!doctype html><html lang="en"><meta charset="utf-8">
<title>vergecal: not built</title>
<body style="font: 1.4rem/1.5 system-ui, sans-serif; background: #0f1720; color: #e6edf3;
padding: 2rem"><h1>The dashboard is not built</h1>
<p>No <code>index.html</code> in <code>{folder}</code>: run <code>make frontend</code>
(or <code>make run</code>) and reload this page.</p></body></html>
"""
"""The page at ``/`` while ``frontend/dist`` (``vite build``'s output) is missing (503)."""


class DashboardAssets(StaticFiles):
    """Vite's hashed files under ``/assets``: a 404, not a 500, while the dashboard is not built."""

    async def check_config(self) -> None:
        """Accept a folder that does not exist yet (``make frontend`` creates it)."""


def create_app(settings: Settings) -> FastAPI:
    """The service for ``settings``; the rig starts when the app does and stops with it.

    Raises:
        RulesError: the alarm rules file is missing or invalid (checked before anything starts).
    """
    alarm_rules = load_rules(settings.alarm_rules)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        store = open_store(settings.data_dir, url=settings.database_url)
        app.state.auth = start_auth(settings, store)
        runtime = RigRuntime(settings)
        runtime.start()
        app.state.settings = settings
        app.state.store = store
        app.state.runtime = runtime
        rig_service = RigService(
            runtime,
            store,
            rig=settings.rig,
            medium=settings.medium,
            deg_per_step=settings.deg_per_step,
        )
        app.state.rig = rig_service
        monitor = Monitor(settings, store, runtime, rules=alarm_rules)
        monitor.start(asyncio.get_running_loop())
        app.state.monitor = monitor
        app.state.capture = CaptureSessions(
            runtime.latest_pair, publish=monitor.hub.publish, motion=rig_service.motion.motion
        )
        app.state.pipeline = start_pipeline(settings, store, runtime)
        app.state.jobs = JobRunner(
            store,
            database_url=settings.database_url,
            parallel=settings.jobs_parallel,
            publish=monitor.hub.publish,
        )
        app.state.jobs.start()
        app.state.live_stream = None
        if app.state.pipeline is not None:
            app.state.live_stream = LiveStream(app.state.pipeline)
            app.state.live_stream.start(asyncio.get_running_loop())
        app.state.viewer = start_viewer(settings, app.state.pipeline)
        try:
            yield
        finally:
            app.state.jobs.stop()
            app.state.viewer.stop()
            app.state.capture.close()
            if app.state.live_stream is not None:
                app.state.live_stream.stop()
            if app.state.pipeline is not None:
                app.state.pipeline.stop()
            monitor.stop()
            rig_service.close()
            runtime.stop()
            store.close()

    # /docs from local files (backend.api.docs_page); no /redoc: it would need the internet
    app = FastAPI(
        title="vergecal", version="0.1.0", lifespan=lifespan, docs_url=None, redoc_url=None
    )
    add_docs_page(app, settings)
    app.add_middleware(AuthMiddleware)
    app.add_exception_handler(RequestValidationError, validation_error_handler)
    app.add_exception_handler(StarletteHTTPException, http_error_handler)
    app.include_router(health.router)
    app.include_router(rig.router)
    app.include_router(auth.router)
    app.include_router(users.router)
    app.include_router(telemetry.router)
    app.include_router(telemetry.ws_router)
    app.include_router(alarms.router)
    app.include_router(dives.router)
    app.include_router(sim.router)
    app.include_router(live.router)
    app.include_router(jobs.router)
    app.include_router(capture.router)
    app.include_router(live.ws_router)
    app.include_router(versions.router)
    app.include_router(preview.router)
    app.include_router(datasets.router)

    @app.get("/", include_in_schema=False)
    def dashboard() -> Response:
        index = settings.frontend_dir / "index.html"
        if not index.is_file():
            return HTMLResponse(NOT_BUILT.format(folder=settings.frontend_dir), status_code=503)
        return FileResponse(index, headers={"Cache-Control": "no-cache"})

    assets = DashboardAssets(directory=settings.frontend_dir / "assets", check_dir=False)
    app.mount("/assets", assets, name="dashboard-assets")  # vite's hashed files: open, cacheable

    return app
