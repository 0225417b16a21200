"""The rectified preview of a stereo version (``backend.versions.preview``): a pair of its own
dataset rectified by it, side by side with horizontal lines, as JPEG; every user may read it,
as every user may read versions."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, HTTPException, Path, Query
from fastapi.responses import Response

from backend.api.deps import CurrentUser, StoreDep
from backend.api.params import MAX_ID
from backend.versions.preview import PreviewError, render_preview

router = APIRouter(prefix="/api/versions", tags=["versions"])

VersionId = Annotated[int, Path(ge=1, le=MAX_ID)]
PairQuery = Annotated[
    str | None,
    Query(
        min_length=1,
        max_length=200,
        pattern=r"^[^\x00]*$",
        description="the pair's name in the version's dataset (default: its first pair)",
    ),
]


@router.get(
    "/{version_id}/rectified",
    response_class=Response,
    responses={
        200: {
            "content": {"image/jpeg": {}},
            "description": "the rectified pair, left and right side by side with horizontal "
            "lines; headers X-Pair (the pair shown), X-Pair-Count (pairs in the dataset) and, "
            "when the board is found in both rectified images, X-Rows-Rms-Px, X-Rows-Max-Px "
            "(the row difference of matched corners, pixels) and X-Rows-Corners",
        }
    },
)
def rectified(
    version_id: VersionId, user: CurrentUser, store: StoreDep, pair: PairQuery = None
) -> Response:
    """A pair of the version's dataset rectified by it (404 no version or pair, 409 no dataset,
    422 not a stereo calibration)."""
    with store.sessions() as session:
        try:
            preview = render_preview(session, store.blobs_dir, version_id, pair)
        except PreviewError as exc:
            raise HTTPException(exc.status, str(exc)) from None
    headers = {
        "Cache-Control": "private, max-age=60",
        "X-Pair": preview.pair.encode("ascii", "replace").decode(),
        "X-Pair-Count": str(len(preview.pairs)),
    }
    if preview.rows is not None:
        headers["X-Rows-Rms-Px"] = f"{preview.rows.rms_px:.4f}"
        headers["X-Rows-Max-Px"] = f"{preview.rows.max_px:.4f}"
        headers["X-Rows-Corners"] = str(preview.rows.corners)
    return Response(preview.jpeg, media_type="image/jpeg", headers=headers)
