"""``GET /api/health``: is the service up, and what is wrong with the rig (no authentication)."""

from __future__ import annotations

from fastapi import APIRouter, Request
from pydantic import BaseModel

from backend.api.deps import RuntimeDep
from backend.viz.service import Viewer

router = APIRouter(prefix="/api", tags=["health"])


class PartPublic(BaseModel):
    """Health of one part of the rig."""

    ok: bool
    detail: str


class ViewerPublic(BaseModel):
    """The 3D viewer (viser): whether it runs, its port and address, or why it is off."""

    enabled: bool
    running: bool
    port: int
    url: str | None
    detail: str


class HealthPublic(BaseModel):
    """The service answers; ``parts`` says which parts of the rig work, ``viewer`` where the 3D
    viewer is (``status`` is "degraded" when a part or an enabled viewer does not work)."""

    status: str
    parts: dict[str, PartPublic]
    viewer: ViewerPublic | None = None


@router.get("/health")
async def health(runtime: RuntimeDep, request: Request) -> HealthPublic:
    """Service health, the state of the cameras and the canister controller, the 3D viewer.

    ``async``: it reads only memory (short locks), so it answers on the event loop with no
    worker-thread hop (docs/service.md, Performance).
    """
    parts = {name: PartPublic(ok=p.ok, detail=p.detail) for name, p in runtime.status().items()}
    ok = all(p.ok for p in parts.values())
    viewer_app: Viewer | None = getattr(request.app.state, "viewer", None)
    viewer = None
    if viewer_app is not None:
        state = viewer_app.status()
        viewer = ViewerPublic.model_validate(state.as_dict(request.url.hostname))
        ok = ok and (state.running or not state.enabled)
    return HealthPublic(status="ok" if ok else "degraded", parts=parts, viewer=viewer)
