"""The live stereo pipeline (``backend.live``): status, settings, measurement, the frame stream."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import (
    APIRouter,
    Body,
    Depends,
    HTTPException,
    Query,
    Request,
    WebSocket,
    status,
)
from fastapi.exceptions import RequestValidationError

from backend.api.deps import CurrentUser, OperatorUser, RuntimeDep
from backend.live.controls import (
    MeasurementPublic,
    NoCalibrationError,
    NotReadyError,
    SettingsChangeError,
    change_settings,
    measure_latest,
)
from backend.live.pipeline import LivePipeline
from backend.live.schemas import LiveStatusPublic
from backend.live.settings import LiveSettings
from backend.live.stream import DEFAULT_QUALITY, LiveStream, StreamOptions, stream_to
from backend.stereo.measure import DEFAULT_WINDOW, Frame, MeasurementError

router = APIRouter(prefix="/api/live", tags=["live"])
ws_router = APIRouter(prefix="/api/ws", tags=["live"])

OFF = "the live pipeline is off (VERGECAL_LIVE=false)"


async def get_pipeline(request: Request) -> LivePipeline:
    """The pipeline started by the application's lifespan (503 when it is switched off)."""
    pipeline: LivePipeline | None = getattr(request.app.state, "pipeline", None)
    if pipeline is None:
        raise HTTPException(status.HTTP_503_SERVICE_UNAVAILABLE, OFF)
    return pipeline


PipelineDep = Annotated[LivePipeline, Depends(get_pipeline)]


OFF_RESPONSE: dict[int | str, dict[str, Any]] = {
    503: {"description": "the live pipeline is switched off"}
}


@router.get("/status", responses=OFF_RESPONSE)
async def live_status(user: CurrentUser, pipeline: PipelineDep) -> LiveStatusPublic:
    """Stage times, frame rate, dropped pairs, left/right skew, the calibration in use."""
    # async: a snapshot under the pipeline's lock, never blocking (no worker-thread hop)
    return LiveStatusPublic.of(pipeline.status())


@router.get("/settings", responses=OFF_RESPONSE)
def live_settings(user: CurrentUser, pipeline: PipelineDep) -> LiveSettings:
    """The matcher, enhancement and cloud settings in force."""
    return pipeline.settings.get()


@router.put(
    "/settings",
    responses={**OFF_RESPONSE, 422: {"description": "an unknown field or a bad value"}},
)
def put_live_settings(
    user: OperatorUser,
    pipeline: PipelineDep,
    change: Annotated[
        dict[str, Any],
        Body(
            description="fields of the settings to change (the shape of GET); a section "
            '(matcher, enhance, cloud) as an object of its changed fields: {"matcher": '
            '{"algorithm": "bm", "block_size": 15}, "enhance": {"clahe": true}}',
        ),
    ],
) -> LiveSettings:
    """Change some settings; the next pair uses them (a bad value changes nothing: 422)."""
    try:
        return change_settings(pipeline, change)
    except SettingsChangeError as exc:
        raise RequestValidationError(
            [{**error, "loc": ["body", *error["loc"]]} for error in exc.errors]
        ) from None


@router.get(
    "/measure",
    responses={
        **OFF_RESPONSE,
        409: {"description": "no calibration in use, or the rig moved since the newest result"},
        422: {"description": "the pixel cannot be measured (outside, no disparity)"},
    },
)
def live_measure(
    user: CurrentUser,
    pipeline: PipelineDep,
    runtime: RuntimeDep,
    x: Annotated[
        float, Query(description="column of the left image (of frame), pixels", allow_inf_nan=False)
    ],
    y: Annotated[
        float, Query(description="row of the left image (of frame), pixels", allow_inf_nan=False)
    ],
    window: Annotated[int, Query(ge=1, le=51, description="window side, odd, pixels")] = (
        DEFAULT_WINDOW
    ),
    frame: Annotated[
        Frame,
        Query(
            description="raw: (x, y) of the raw left image; rectified: of the rectified left "
            "image (the live stream's left image and disparity when a calibration is in use)"
        ),
    ] = "raw",
) -> MeasurementPublic:
    """Range at a pixel of the newest left image (raw or rectified), as ``vergecal measure``."""
    try:
        return measure_latest(pipeline, runtime.latest_pair(), x, y, window=window, frame=frame)
    except NotReadyError as exc:
        raise HTTPException(status.HTTP_503_SERVICE_UNAVAILABLE, str(exc)) from None
    except NoCalibrationError as exc:
        raise HTTPException(status.HTTP_409_CONFLICT, str(exc)) from None
    except MeasurementError as exc:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, str(exc)) from None


@ws_router.websocket("/live")
async def live_ws(
    websocket: WebSocket,
    user: CurrentUser,
    images: Annotated[
        str | None, Query(description="comma-separated: left,right,disparity")
    ] = None,
    quality: int = DEFAULT_QUALITY,
    max_fps: float | None = None,
    lines: int = 0,
    ack: bool = False,
) -> None:
    """Live frames: a ``hello``, then per result a JSON header and one binary message per image.

    Authenticated with ``?token=``. A binary message is the image's name, a newline and the JPEG.
    A client slower than the pipeline gets only the newest frames (``client.missed`` counts the
    rest). With ``ack=true`` the client sends a message after each frame and the next waits for
    it (newest-only end to end). Bad options: closed with code 1008 and the reason; pipeline
    off: 1013.
    """
    await websocket.accept()
    stream: LiveStream | None = getattr(websocket.app.state, "live_stream", None)
    if stream is None:
        await websocket.close(status.WS_1013_TRY_AGAIN_LATER, OFF)
        return
    try:
        options = StreamOptions.parse(images, quality, max_fps, lines, ack)
    except ValueError as exc:
        await websocket.close(status.WS_1008_POLICY_VIOLATION, str(exc)[:120])
        return
    await stream_to(websocket, stream, options)
