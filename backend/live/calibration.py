"""Which calibration the live pipeline uses at a verge position and medium.

The rules, in order (``choose_calibration``; pure, given the documents):

1. ``exact``: the active stereo version of the rig and medium whose ``verge_steps`` is S.
2. ``predicted``: the active verged model's prediction at S (``predicted_calibration``); outside
   the model's calibrated positions only with ``allow_extrapolation`` (and then with a warning).
3. ``other_position``: the active stereo version made at another (or no recorded) position, with a
   warning such as "calibration for S=0 used at S=-2" for the dashboard to show.
4. ``none``: no usable calibration; the pipeline still shows the raw images.

The store holds one active stereo version per rig and medium (``calib_store`` slots), so rule 1
and rule 3 look at the same version: it is exact when its position matches. S is the symmetric
verge position (both steppers at S); an asymmetric pair of positions has no S, and only rule 3
(with a warning) applies. ``load_calibration`` is the thin part that reads the store.

The image size: the rectification stage scales a calibration to the frames' size when the two
have one aspect ratio (a camera streaming at half size). ``with_frame_size`` adds a warning
when the frames are not the calibration's size scaled by one factor (within rounding,
``SIZE_TOLERANCE_PX``): another camera's calibration (OpenCV's 640x480 sample on 646x482
frames), whose ranges are doubtful even where the scaling works.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from sqlalchemy import select
from sqlalchemy.exc import SQLAlchemyError

from backend.calibration.verged import VergedError, VergedModel, predicted_calibration
from backend.live.rectify_stage import ASPECT_TOLERANCE
from backend.stereo.calib_file import CalibrationFileError, stereo_model_from_dict
from backend.stereo.model import StereoModel
from calib_store import versions
from calib_store.db import Store, StoreError
from calib_store.models import Rig

log = logging.getLogger(__name__)

HOW = ("exact", "predicted", "other_position", "none")
"""How a live calibration was chosen (``LiveCalibration.how``)."""

SIZE_TOLERANCE_PX = 1.0
"""How far each side of a frame may be from the calibration's scaled by one factor, pixels
(the rounding of a camera's reduced resolutions: 1292x964 at half size is 646x482)."""

NO_CALIBRATION = "no active calibration: raw images only"
"""The warning of rule 4 without a more precise reason (also a fresh store: no rig yet)."""


@dataclass(frozen=True)
class StoredDocument:
    """A stored version's document, as the choice rules need it.

    Attributes:
        version_id: the version's id in the store.
        verge_steps: the ``verge_steps`` JSON of the version (None, an integer or a list).
        parameters: the calibration document (a stereo calibration or a verged model).
    """

    version_id: int
    verge_steps: Any
    parameters: dict[str, Any]


@dataclass(frozen=True)
class LiveCalibration:
    """The calibration the live pipeline uses for one verge position.

    Attributes:
        model: the stereo model, or None (``how == "none"``: raw images only).
        version_ids: the store versions it comes from (the stereo version, or the verged model).
        how: one of ``HOW``.
        verge_steps: the verge position S it was chosen for, steps (None: unknown/asymmetric).
        key: identifies the calibration for caches ("v12", "v7@S=-2"); equal keys, equal models.
        warnings: one line each, for the dashboard (another position, extrapolation, errors).
    """

    model: StereoModel | None
    version_ids: tuple[int, ...]
    how: str
    verge_steps: int | None
    key: str
    warnings: tuple[str, ...] = ()

    def as_dict(self) -> dict[str, Any]:
        """The JSON object of the choice (no model parameters)."""
        return {
            "how": self.how,
            "version_ids": list(self.version_ids),
            "verge_steps": self.verge_steps,
            "key": self.key,
            "medium": None if self.model is None else self.model.medium,
            "warnings": list(self.warnings),
        }


def size_warning(
    calibration: LiveCalibration,
    frame_size: tuple[int, int],
    *,
    tolerance_px: float = SIZE_TOLERANCE_PX,
) -> str | None:
    """Why a calibration does not fit the frames' size, or None when it does.

    Args:
        calibration: the calibration chosen (None model: nothing to say).
        frame_size: (width, height) of the camera frames, pixels.
        tolerance_px: how far each side may be from the calibration's size scaled by one
            factor, pixels.

    Returns:
        "calibration v3 is for 640x480 images, the cameras give 646x482: scaled; ranges are
        doubtful" (or "...: another aspect ratio, not usable" beyond the rectification's own
        tolerance), or None for the calibration's size or a clean scale of it.
    """
    model = calibration.model
    if model is None:
        return None
    w, h = (int(v) for v in model.image_size)
    fw, fh = (int(v) for v in frame_size)
    if (fw, fh) == (w, h) or min(w, h, fw, fh) <= 0:
        return None
    # one scale factor s with |fw - s w| <= tol and |fh - s h| <= tol: the two ranges overlap
    low = max((fw - tolerance_px) / w, (fh - tolerance_px) / h)
    high = min((fw + tolerance_px) / w, (fh + tolerance_px) / h)
    if low <= high:
        return None
    sx, sy = fw / w, fh / h
    usable = abs(sx - sy) <= ASPECT_TOLERANCE * max(sx, sy)
    what = "scaled; ranges are doubtful" if usable else "another aspect ratio, not usable"
    return (
        f"calibration {calibration.key} is for {w}x{h} images, the cameras give {fw}x{fh}: {what}"
    )


def with_frame_size(calibration: LiveCalibration, frame_size: tuple[int, int]) -> LiveCalibration:
    """The calibration with ``size_warning``'s warning added (itself when there is none)."""
    warning = size_warning(calibration, frame_size)
    if warning is None or warning in calibration.warnings:
        return calibration
    return dataclasses.replace(calibration, warnings=(*calibration.warnings, warning))


def verge_position(steps: tuple[int, int] | None) -> int | None:
    """The symmetric verge position S of (left, right) steps; None if unequal or unknown."""
    if steps is None:
        return None
    left, right = steps
    return int(left) if left == right else None


def document_position(verge_steps: Any) -> int | None:
    """The verge position a stereo version holds for: an integer, or a list of equal integers."""
    if isinstance(verge_steps, bool):
        return None
    if isinstance(verge_steps, int):
        return verge_steps
    if isinstance(verge_steps, float) and verge_steps.is_integer():
        return int(verge_steps)
    if isinstance(verge_steps, list) and verge_steps and len(set(map(str, verge_steps))) == 1:
        return document_position(verge_steps[0])
    return None


def choose_calibration(
    verge_steps: int | None,
    *,
    stereo: StoredDocument | None,
    verged: StoredDocument | None,
    allow_extrapolation: bool = False,
) -> LiveCalibration:
    """Apply the rules of the module doc.

    Args:
        verge_steps: the current symmetric verge position S, steps; None when unknown.
        stereo: the active stereo version of the rig and medium, or None.
        verged: the active verged model of the rig and medium, or None.
        allow_extrapolation: use the verged model outside its calibrated positions.

    Returns:
        The choice; a malformed document is skipped with a warning, never raised.
    """
    warnings: list[str] = []
    s = verge_steps
    stereo_model = None
    stereo_at: int | None = None
    if stereo is not None:
        stereo_at = document_position(stereo.verge_steps)
        try:
            stereo_model = stereo_model_from_dict(stereo.parameters)
        except CalibrationFileError as exc:
            warnings.append(f"stereo version {stereo.version_id} is unusable: {exc}")
    if stereo is not None and stereo_model is not None and s is not None and stereo_at == s:
        return LiveCalibration(
            stereo_model, (stereo.version_id,), "exact", s, f"v{stereo.version_id}", tuple(warnings)
        )
    if verged is not None and s is not None:
        predicted = _predict(verged, s, allow_extrapolation, warnings)
        if predicted is not None:
            return LiveCalibration(
                predicted,
                (verged.version_id,),
                "predicted",
                s,
                f"v{verged.version_id}@S={s}",
                tuple(warnings),
            )
    if stereo is not None and stereo_model is not None:
        made_at = "no recorded position" if stereo_at is None else f"S={stereo_at}"
        used_at = "an unknown position" if s is None else f"S={s}"
        warnings.append(
            f"calibration for {made_at} used at {used_at} (version {stereo.version_id})"
        )
        return LiveCalibration(
            stereo_model,
            (stereo.version_id,),
            "other_position",
            s,
            f"v{stereo.version_id}",
            tuple(warnings),
        )
    if not warnings:
        warnings.append(NO_CALIBRATION)
    return LiveCalibration(None, (), "none", s, "none", tuple(warnings))


def _predict(
    verged: StoredDocument, s: int, allow_extrapolation: bool, warnings: list[str]
) -> StereoModel | None:
    """The verged model's stereo model at S, or None (the reason appended to ``warnings``)."""
    try:
        model = VergedModel.from_dict(verged.parameters)
    except ValueError as exc:
        warnings.append(f"verged model version {verged.version_id} is unusable: {exc}")
        return None
    try:
        doc = predicted_calibration(model, s, allow_extrapolation=allow_extrapolation)
    except VergedError as exc:
        warnings.append(f"verged model version {verged.version_id}: {exc}")
        return None
    if doc["extrapolated"]:
        warnings.append(
            f"verged model version {verged.version_id} extrapolated to S={s} "
            f"(calibrated positions {list(model.positions)})"
        )
    try:
        return stereo_model_from_dict(doc)
    except CalibrationFileError as exc:
        warnings.append(f"verged model version {verged.version_id} predicts no usable model: {exc}")
        return None


def load_calibration(
    store: Store,
    rig: str,
    medium: str,
    verge_steps: int | None,
    *,
    allow_extrapolation: bool = False,
) -> LiveCalibration:
    """Read the active stereo version and verged model of ``rig`` and ``medium``, then choose.

    Args:
        store: the calibration store.
        rig: the rig's name in the store.
        medium: "air" or "water".
        verge_steps: the current symmetric verge position S, steps, or None.
        allow_extrapolation: see ``choose_calibration``.

    Returns:
        The choice; an unreadable store gives ``how == "none"`` with a warning, and so does a rig
        that is not in the store yet (a fresh start): ``NO_CALIBRATION``, naming the rigs the
        store has, if any.
    """
    try:
        with store.sessions() as session:
            rigs = list(session.scalars(select(Rig.name).order_by(Rig.name)))
            if rig not in rigs:  # nothing was calibrated for it yet
                warning = NO_CALIBRATION
                if rigs:
                    warning += f" (no rig {rig!r} in the store; its rigs: {', '.join(rigs)})"
                return LiveCalibration(None, (), "none", verge_steps, "none", (warning,))
            docs = []
            for kind in ("stereo", "verged_model"):
                # list_versions, not active_version: a reader takes no row lock
                active = versions.list_versions(
                    session, rig=rig, kind=kind, medium=medium, state="active"
                )
                docs.append(
                    None
                    if not active
                    else StoredDocument(
                        active[-1].id, active[-1].verge_steps, dict(active[-1].parameters)
                    )
                )
    except (StoreError, SQLAlchemyError) as exc:
        return LiveCalibration(None, (), "none", verge_steps, "none", (f"store: {exc}",))
    return choose_calibration(
        verge_steps, stereo=docs[0], verged=docs[1], allow_extrapolation=allow_extrapolation
    )


def store_loader(
    store: Store, rig: str, medium: str
) -> Callable[[int | None, bool], LiveCalibration]:
    """The pipeline's calibration loader for one rig and medium of ``store``."""

    def load(verge_steps: int | None, allow_extrapolation: bool) -> LiveCalibration:
        return load_calibration(
            store, rig, medium, verge_steps, allow_extrapolation=allow_extrapolation
        )

    return load
