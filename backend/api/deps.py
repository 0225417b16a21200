"""Dependencies shared by the routes (``Annotated`` aliases, as in the FastAPI template)."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from backend.runtime import RigRuntime


def get_runtime(request: Request) -> RigRuntime:
    """The rig runtime started by the application's lifespan."""
    runtime: RigRuntime = request.app.state.runtime
    return runtime


RuntimeDep = Annotated[RigRuntime, Depends(get_runtime)]
