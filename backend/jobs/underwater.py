"""The underwater job: an in-air stereo version made fit for water, as ``vergecal calibrate
underwater --air CALIB.json --method scale|maris|refractive``.

``scale`` needs no dataset (focal lengths x n_water); ``maris`` a dataset of pipe pairs in water
(with, optionally, the label images ``masks/NAME.png`` of the left views), searched for the dK1,
dK2 that make the pipes straightest, with progress per stage (match, search, refine);
``refractive`` a dataset of in-water chessboard pairs (progress per pair), or ``port_from``: the
ports of another refractive version. The result is a draft water ``stereo`` version whose method
is the document's (``underwater.method``), its parent the air version, its verge position the air
version's, with a dataset of the pairs used (and their corner caches).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from sqlalchemy.orm import Session

from backend.calibration.board import ChessBoard
from backend.calibration.documents import document_from_dict
from backend.calibration.refractive import calibrate_refractive, with_ports
from backend.calibration.underwater import MarisSettings, refine_maris, scale_to_water
from backend.jobs.detection import corner_files, detect_folder_pairs
from backend.jobs.inputs import (
    JobContext,
    JobError,
    JobInputError,
    input_dataset,
    input_version,
    materialise,
    pair_names,
)
from backend.jobs.results import JobResult, folder_files
from backend.provenance import code_version
from backend.stereo import FlatPort, stereo_model_to_dict
from backend.stereo.calib_file import CalibrationFileError, stereo_model_from_dict
from backend.stereo.model import StereoModel
from calib_store.models import Version
from hw.cameras.pairs import scan_pairs

METHODS = ("scale", "maris", "refractive")
MIN_REFRACTIVE_VIEWS = 3
"""In-water chessboard pairs the refractive fit needs (``backend.calibration.refractive``)."""


@dataclass(frozen=True)
class UnderwaterInputs:
    """What an underwater job converts (defaults as the CLI's).

    Attributes:
        air: id of the in-air pinhole ``stereo`` version.
        method: ``"scale"``, ``"maris"`` or ``"refractive"``.
        dataset: the pairs (maris: pipes; refractive: chessboard in water); None for scale.
        n_water: refractive index of the water.
        search: maris grid search, ``"fast"`` or ``"exhaustive"``.
        dk_max: maris: upper end of the dK1, dK2 search.
        dk_step: maris: grid step.
        range_m: maris: (min, max) working depths of the pipes, metres.
        cols: refractive: inner corners per row, or None: the air version's board.
        rows: refractive: inner corners per column.
        square_m: refractive: square size, metres.
        port_thickness_m: refractive: glass thickness, metres.
        n_glass: refractive: refractive index of the glass.
        port_distance_m: refractive: start value of the port distance, metres.
        port_from: refractive: id of a refractive version whose ports are taken (no dataset).
        subpix_window: refractive: ``cornerSubPix`` half window, pixels.
        rig: the rig's name in the store, or None: the air version's rig.
    """

    air: int
    method: str
    dataset: int | None = None
    n_water: float = 1.333
    search: str = "fast"
    dk_max: float = 0.3
    dk_step: float = 0.006
    range_m: tuple[float, float] = (1.0, 6.0)
    cols: int | None = None
    rows: int | None = None
    square_m: float | None = None
    port_thickness_m: float = 0.008
    n_glass: float = 1.49
    port_distance_m: float = 0.03
    port_from: int | None = None
    subpix_window: int = 5
    rig: str | None = None


def air_model(version: Version) -> StereoModel:
    """The in-air pinhole model of a stereo version.

    Raises:
        JobInputError: a refractive one (or a document the stereo loader refuses).
    """
    try:
        model = stereo_model_from_dict(version.parameters)
    except CalibrationFileError as exc:
        raise JobInputError("air", f"version {version.id}: {exc}") from None
    if model.refractive:
        raise JobInputError(
            "air", f"version {version.id} is a refractive calibration: air must be an in-air one"
        )
    return model


def ports_model(version: Version) -> StereoModel:
    """The refractive model of the ``port_from`` version (its ports)."""
    try:
        model = stereo_model_from_dict(version.parameters)
    except CalibrationFileError as exc:
        raise JobInputError("port_from", f"version {version.id}: {exc}") from None
    if not model.refractive:
        raise JobInputError(
            "port_from", f"version {version.id} has no ports: port_from must be a refractive one"
        )
    return model


def board_of(inputs: UnderwaterInputs, air: Version) -> ChessBoard | None:
    """The refractive fit's chessboard: the inputs', else the air version's (None: neither)."""
    if inputs.cols is not None and inputs.rows is not None and inputs.square_m is not None:
        return ChessBoard(inputs.cols, inputs.rows, inputs.square_m)
    spec: Any = air.parameters.get("board")
    try:
        return ChessBoard(int(spec["cols"]), int(spec["rows"]), float(spec["square_m"]))
    except (KeyError, TypeError, ValueError):
        return None


def check_underwater(session: Session, inputs: UnderwaterInputs) -> None:
    """Refuse what ``vergecal calibrate underwater`` refuses, before the job is queued."""
    air = input_version(
        session,
        inputs.air,
        field="air",
        kind="stereo",
        medium="air",
        what="an in-air stereo calibration",
    )
    model = air_model(air)
    if inputs.method == "scale":
        if inputs.dataset is not None:
            raise JobInputError("dataset", "method scale takes no dataset")
        return
    if inputs.port_from is not None:
        if inputs.dataset is not None:
            raise JobInputError("port_from", "give port_from or a dataset, not both")
        ports = input_version(
            session, inputs.port_from, field="port_from", kind="stereo", medium="water"
        )
        try:
            with_ports(model, ports_model(ports))
        except ValueError as exc:
            raise JobInputError("port_from", f"version {inputs.port_from}: {exc}") from None
        return
    if inputs.dataset is None:
        raise JobInputError("dataset", f"method {inputs.method} needs a dataset of pairs")
    at_least = MIN_REFRACTIVE_VIEWS if inputs.method == "refractive" else 1
    pair_names(input_dataset(session, inputs.dataset), at_least=at_least)
    if inputs.method == "refractive" and board_of(inputs, air) is None:
        raise JobInputError(
            "board", f"version {inputs.air} names no chessboard: give board and square_m"
        )


def compute_underwater(ctx: JobContext) -> JobResult:
    """Run the method on the air version (and the pairs); the water version to save."""
    inputs: UnderwaterInputs = ctx.inputs
    air = input_version(ctx.session, inputs.air, field="air", kind="stereo", medium="air")
    model = air_model(air)
    files: dict[str, Path] = {}
    folder = ctx.work / "pairs"
    if inputs.dataset is not None:
        materialise(ctx.store, input_dataset(ctx.session, inputs.dataset), folder)
        files = folder_files(folder)
    if inputs.method == "scale":
        water = scale_to_water(model, n_water=inputs.n_water)
        details: dict[str, Any] = {"method": "scale", "n_water": inputs.n_water}
    elif inputs.method == "maris":
        water, details = _maris(ctx, model, folder)
    elif inputs.port_from is not None:
        ports = input_version(ctx.session, inputs.port_from, field="port_from", kind="stereo")
        water = with_ports(model, ports_model(ports))
        details = {
            "method": "refractive",
            "ports_from": f"version {inputs.port_from}",
            "n_water": water.left.port.n_water if water.left.port else None,
        }
    else:
        water, details = _refractive(ctx, model, board_of(inputs, air), folder)
        files.update(corner_files(ctx.work / "corners"))
    data = {
        **stereo_model_to_dict(water),
        "underwater": details,
        "provenance": {
            "job": ctx.job_id,
            "air_version": inputs.air,
            **({"dataset": inputs.dataset} if inputs.dataset is not None else {}),
            "code_version": code_version(),
        },
    }
    on = f" on dataset {inputs.dataset}" if inputs.dataset is not None else ""
    return JobResult(
        rig=inputs.rig or air.rig.name,
        document=document_from_dict(data, medium="water"),
        notes=f"underwater job {ctx.job_id} ({inputs.method}) of version {inputs.air}{on}",
        files=files,
        verge_steps=air.verge_steps,
        parent=air.id,
    )


MARIS_SPAN = (0.05, 0.9)
"""The part of the job's progress the maris refinement takes (match 5-15 %, search to 85 %)."""


def _maris(ctx: JobContext, air: StereoModel, folder: Path) -> tuple[StereoModel, dict[str, Any]]:
    inputs: UnderwaterInputs = ctx.inputs
    settings = MarisSettings(
        dk1_range=(0.0, inputs.dk_max),
        dk2_range=(0.0, inputs.dk_max),
        step=inputs.dk_step,
        search=inputs.search,
        range_m=(float(inputs.range_m[0]), float(inputs.range_m[1])),
    )
    start, end = MARIS_SPAN
    shares = {"match": (start, start + 0.1), "search": (start + 0.1, end - 0.05)}

    def progress(stage: str, fraction: float) -> None:
        lo, hi = shares.get(stage, (end - 0.05, end))
        label = f"search {100 * fraction:.0f}%" if stage == "search" else stage
        ctx.progress(label, lo + (hi - lo) * fraction)

    pairs = pipe_pairs(folder, air.image_size)
    result = refine_maris(
        scale_to_water(air, n_water=inputs.n_water), pairs, settings=settings, progress=progress
    )
    details = result.to_dict()
    details.pop("model", None)
    details["n_water"] = inputs.n_water
    return result.model, details


def pipe_pairs(
    folder: Path, size: tuple[int, int]
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray | None]]:
    """(left, right, labels) per pair of a pipes folder; labels from ``masks/NAME.png`` or None.

    Raises:
        JobError: an unreadable image, an image or mask of another size than the calibration,
            a mask that is not a single-channel label image.
    """
    pairs = []
    for name, left_path, right_path in scan_pairs(folder).pairs:
        left = _image(left_path, cv2.IMREAD_COLOR, size, "image")
        right = _image(right_path, cv2.IMREAD_COLOR, size, "image")
        mask = folder / "masks" / f"{name}.png"
        labels = _image(mask, cv2.IMREAD_UNCHANGED, size, "mask") if mask.is_file() else None
        pairs.append((left, right, labels))
    if not pairs:
        raise JobError("the dataset holds no image pairs")
    return pairs


def _image(path: Path, flags: int, size: tuple[int, int], what: str) -> np.ndarray:
    image = cv2.imread(str(path), flags)
    name = path.relative_to(path.parents[1]) if what == "mask" else path.name
    if image is None:
        raise JobError(f"cannot read {what} {name} (not an image, or corrupt)")
    if image.shape[1] != size[0] or image.shape[0] != size[1]:
        raise JobError(
            f"{what} {name} is {image.shape[1]}x{image.shape[0]}, the calibration is "
            f"{size[0]}x{size[1]}"
        )
    if what == "mask" and image.ndim != 2:
        raise JobError(f"mask {name} must be a single-channel label image (0 = ignore)")
    return image


def _refractive(
    ctx: JobContext, air: StereoModel, board: ChessBoard | None, folder: Path
) -> tuple[StereoModel, dict[str, Any]]:
    inputs: UnderwaterInputs = ctx.inputs
    if board is None:
        raise JobError(f"version {inputs.air} names no chessboard: give board and square_m")
    port = FlatPort(inputs.port_distance_m, inputs.port_thickness_m, inputs.n_glass, inputs.n_water)
    detections = detect_folder_pairs(
        folder,
        board,
        cache_dir=ctx.work / "corners",
        subpix_window=inputs.subpix_window,
        progress=ctx.progress,
        span=(0.05, 0.6),
    )
    ctx.progress("fit ports", 0.6)
    result = calibrate_refractive(air, detections, board, port=port)
    details = {
        "method": "refractive",
        "board": board.to_dict(),
        "port": {"thickness_m": port.thickness_m, "n_glass": port.n_glass},
        "n_water": inputs.n_water,
        **result.to_dict(),
    }
    return result.model, details
