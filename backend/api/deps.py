"""Dependencies shared by the routes (``Annotated`` aliases, as in the FastAPI template)."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from backend.config import Settings
from backend.runtime import RigRuntime
from calib_store.db import Store


def get_runtime(request: Request) -> RigRuntime:
    """The rig runtime started by the application's lifespan."""
    runtime: RigRuntime = request.app.state.runtime
    return runtime


RuntimeDep = Annotated[RigRuntime, Depends(get_runtime)]


def get_store(request: Request) -> Store:
    """The calibration store opened by the application's lifespan."""
    store: Store = request.app.state.store
    return store


StoreDep = Annotated[Store, Depends(get_store)]


def get_settings(request: Request) -> Settings:
    """The settings the application was created with."""
    settings: Settings = request.app.state.settings
    return settings


SettingsDep = Annotated[Settings, Depends(get_settings)]
