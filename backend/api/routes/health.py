"""``GET /api/health``: is the service up, and what is wrong with the rig (no authentication)."""

from __future__ import annotations

from fastapi import APIRouter
from pydantic import BaseModel

from backend.api.deps import RuntimeDep

router = APIRouter(prefix="/api", tags=["health"])


class PartPublic(BaseModel):
    """Health of one part of the rig."""

    ok: bool
    detail: str


class HealthPublic(BaseModel):
    """The service answers; ``parts`` says which parts of the rig work."""

    status: str
    parts: dict[str, PartPublic]


@router.get("/health")
def health(runtime: RuntimeDep) -> HealthPublic:
    """Service health and the state of the cameras and the canister controller."""
    parts = {name: PartPublic(ok=p.ok, detail=p.detail) for name, p in runtime.status().items()}
    status = "ok" if all(p.ok for p in parts.values()) else "degraded"
    return HealthPublic(status=status, parts=parts)
