"""The live stereo pipeline (``backend.live``): its status, read-only."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, HTTPException, Request, status

from backend.api.deps import CurrentUser
from backend.live.pipeline import LivePipeline
from backend.live.schemas import LiveStatusPublic

router = APIRouter(prefix="/api/live", tags=["live"])


def get_pipeline(request: Request) -> LivePipeline:
    """The pipeline started by the application's lifespan (503 when it is switched off)."""
    pipeline: LivePipeline | None = getattr(request.app.state, "pipeline", None)
    if pipeline is None:
        raise HTTPException(
            status.HTTP_503_SERVICE_UNAVAILABLE, "the live pipeline is off (VERGECAL_LIVE=false)"
        )
    return pipeline


PipelineDep = Annotated[LivePipeline, Depends(get_pipeline)]


@router.get(
    "/status",
    responses={503: {"description": "the live pipeline is switched off"}},
)
def live_status(user: CurrentUser, pipeline: PipelineDep) -> LiveStatusPublic:
    """Stage times, frame rate, dropped pairs, left/right skew, the calibration in use."""
    return LiveStatusPublic.of(pipeline.status())
