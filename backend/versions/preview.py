"""The rectified preview of a stereo version: one pair of its own dataset, rectified by it.

``GET /api/versions/{id}/rectified?pair=NAME`` calls ``render_preview``: the version's document
gives the stereo model and the board (a chessboard version's ``board``), its dataset the raw
pair (the pairs a stereo job calibrated from), and ``backend.calibration.preview`` the image and
the corners' row agreement. Refusals are ``PreviewError`` with the HTTP status to answer.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np

from backend.calibration.board import ChessBoard
from backend.calibration.preview import RowAgreement, rectified_preview
from backend.jobs.inputs import dataset_pairs
from backend.stereo.calib_file import CalibrationFileError, stereo_model_from_dict
from calib_store import blobs, versions
from calib_store.db import StoreError

if TYPE_CHECKING:
    from pathlib import Path

    from sqlalchemy.orm import Session

JPEG_QUALITY = 85


class PreviewError(ValueError):
    """A preview that cannot be made; one line, and the HTTP status (404, 409, 422)."""

    def __init__(self, message: str, *, status: int) -> None:
        super().__init__(message)
        self.status = status


@dataclass(frozen=True)
class Preview:
    """A rendered preview.

    Attributes:
        jpeg: the side-by-side rectified pair, JPEG.
        pair: the pair shown.
        pairs: every pair of the version's dataset, in its order.
        rows: the corners' row agreement, or None (no board, or not seen whole in both).
    """

    jpeg: bytes
    pair: str
    pairs: list[str]
    rows: RowAgreement | None


def render_preview(
    session: Session, blobs_dir: Path, version_id: int, pair: str | None = None
) -> Preview:
    """The rectified preview of pair ``pair`` (default: the dataset's first) of a version.

    Raises:
        PreviewError: no such version (404) or pair (404); a version that is not a stereo
            calibration (422) or has no dataset of pairs (409); images it cannot rectify (422,
            "cannot rectify pair P by version V: ...": another size, the right camera not to the
            right, an extreme distortion, an OpenCV error), never a 500 nor a broken image.
    """
    try:
        version = versions.get_version(session, version_id)
    except StoreError as exc:
        raise PreviewError(str(exc), status=404) from None
    if version.kind != "stereo":
        raise PreviewError(
            f"version {version_id} is a {version.kind} version: a rectified preview needs a "
            "stereo calibration",
            status=422,
        )
    try:
        model = stereo_model_from_dict(version.parameters)
    except CalibrationFileError as exc:
        raise PreviewError(f"version {version_id}: {exc}", status=422) from None
    pairs = [] if version.dataset is None else dataset_pairs(version.dataset)
    if not pairs:
        raise PreviewError(
            f"version {version_id} has no dataset of image pairs to preview (an import keeps "
            "only its file)",
            status=409,
        )
    names = [name for name, _, _ in pairs]
    chosen = names[0] if pair is None else pair
    if chosen not in names:
        raise PreviewError(
            f"no pair {chosen!r} in version {version_id}'s dataset (its pairs: "
            f"{', '.join(names[:10])}{', ...' if len(names) > 10 else ''})",
            status=404,
        )
    _, left_file, right_file = pairs[names.index(chosen)]
    manifest = blobs.manifest(version.dataset)  # type: ignore[arg-type]
    images = []
    for name in (left_file, right_file):
        data = blobs.read_blob(blobs_dir, manifest[name])
        image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        if image is None:
            raise PreviewError(f"{name} of version {version_id} does not decode", status=422)
        images.append(image)
    board_data = version.parameters.get("board")
    board = None
    if isinstance(board_data, dict):
        board = ChessBoard(
            int(board_data["cols"]), int(board_data["rows"]), float(board_data["square_m"])
        )
    try:
        preview = rectified_preview(model, images[0], images[1], board=board)
        ok, encoded = cv2.imencode(".jpg", preview.image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    except (ValueError, cv2.error) as exc:  # a model OpenCV cannot rectify by: one line, 422
        message = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise PreviewError(
            f"cannot rectify pair {chosen} by version {version_id}: {message}", status=422
        ) from None
    if not ok:
        raise PreviewError(
            f"cannot rectify pair {chosen} by version {version_id}: the image does not encode",
            status=422,
        )
    return Preview(encoded.tobytes(), chosen, names, preview.rows)
