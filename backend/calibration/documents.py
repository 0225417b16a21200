"""Calibration documents of every kind the store keeps, read and validated before they are stored.

``vergecal store import`` (and the service's import) hands any file here: a stereo calibration in
one of the store's formats (``calib_store.formats``: opencv, ros, kalibr, json; every stereo method
writes one: chessboard, scale, maris, refractive, a verged model's prediction), a verged model
(``kind: "verged_model"``, ``backend.calibration.verged``) or a distance curve
(``kind: "distance_curve"``, ``backend.calibration.curve``). The last two exist as JSON only and
are validated by reading them into their own classes, then stored in their normalised form (the
classes' ``to_dict``), so whatever the store holds can be read back by the code that uses it.

Where the versions of one rig and medium go: every stereo method shares the kind ``"stereo"`` (one
active water calibration per rig is what the live pipeline uses, whichever method made it); the
method is the version's ``method`` (``calib_store.calibration.calibration_method``). The
store's kind ``"underwater"`` is for correction-only documents, which no command writes yet, and
``"intrinsics"`` for single-camera ones.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from backend.calibration.curve import KIND as CURVE_KIND
from backend.calibration.curve import DistanceCurve
from backend.calibration.verged import KIND as VERGED_KIND
from backend.calibration.verged import VergedModel
from calib_store.calibration import MEDIA
from calib_store.formats import FormatError, export_calibration, import_calibration, json_format
from calib_store.formats.common import read_text

JSON_ONLY_KINDS = (VERGED_KIND, CURVE_KIND)
"""Kinds that have no place in the opencv, ros and kalibr formats: json export only."""

STEREO_METRIC_KEYS = (
    "rms_px",
    "epipolar_rms_px",
    "epipolar_mean_abs_px",
    "per_view_rms_px",
    "views_used",
    "views_rejected",
    "uncertainty",
    "coverage",
)
"""Fields of a stereo document copied into the version's metrics."""


@dataclass(frozen=True)
class Document:
    """A validated calibration document and what the store files it under.

    Attributes:
        kind: the store's kind: ``"stereo"``, ``"verged_model"`` or ``"distance_curve"``.
        medium: ``"air"`` or ``"water"``.
        verge_steps: the stepper position(s) it holds for: an int, a list of ints (a verged model:
            the positions it was fitted on), or None.
        parameters: the normalised document (JSON object).
        metrics: its quality figures (JSON object).
    """

    kind: str
    medium: str
    verge_steps: int | list[int] | None
    parameters: dict[str, Any]
    metrics: dict[str, Any]


def read_document(
    path: str | Path,
    fmt: str | None = None,
    *,
    medium: str | None = None,
    verge_steps: int | None = None,
) -> Document:
    """Read and validate a calibration file of any kind.

    Args:
        path: the file (a folder for a ros export).
        fmt: "opencv", "ros", "kalibr" or "json"; None guesses it from the content.
        medium: "air" or "water" for files that do not record it; a file that records another
            medium is refused.
        verge_steps: the verge position S (steps) of a stereo calibration or a distance curve
            whose file does not record it (opencv, ros, kalibr never do; the project's json
            does); a file that records another position is refused. None: the file's, if any.

    Raises:
        FormatError: one line naming the file and what is wrong; nothing is half-read.
    """
    path = Path(path)
    data = _json_object(path) if fmt in (None, "json") and path.is_file() else None
    if data is not None and data.get("kind") in JSON_ONLY_KINDS:
        try:
            return document_from_dict(data, medium=medium, verge_steps=verge_steps)
        except ValueError as exc:
            raise FormatError(f"{path}: {exc}") from None
    doc = import_calibration(path, fmt, medium=medium)
    try:
        return document_from_dict(doc, medium=medium, verge_steps=verge_steps)
    except FormatError:
        raise
    except ValueError as exc:
        raise FormatError(f"{path}: {exc}") from None


def document_from_dict(
    data: Any, *, medium: str | None = None, verge_steps: int | None = None
) -> Document:
    """Validate a calibration JSON object of any kind (see ``read_document``).

    Raises:
        ValueError: not a known kind, a malformed document, or a medium or verge position that
            disagrees with the one asked for.
    """
    if not isinstance(data, dict):
        raise ValueError("a calibration document is a JSON object")
    kind = data.get("kind")
    if kind == VERGED_KIND:
        model = VergedModel.from_dict(data)
        if verge_steps is not None:
            raise ValueError(
                "a verged model holds its own verge positions "
                f"{list(model.positions)}: give no verge position"
            )
        return _document(kind, model.medium, medium, list(model.positions), model.to_dict(), {})
    if kind == CURVE_KIND:
        curve = DistanceCurve.from_dict(data)
        if curve.medium is None and medium is not None:  # the stored curve says its medium
            curve = dataclasses.replace(curve, medium=medium)
        steps = _verge_steps(curve.verge_steps, verge_steps)
        curve = dataclasses.replace(curve, verge_steps=steps)
        metrics = {"rmse_percent": curve.rmse_percent, "max_error_percent": curve.max_error_percent}
        return _document(kind, curve.medium, medium, steps, curve.to_dict(), metrics)
    from calib_store.calibration import normalize_calibration

    doc = normalize_calibration(data)
    metrics = {k: doc[k] for k in STEREO_METRIC_KEYS if k in doc}
    steps = _verge_steps(doc.get("verge_steps"), verge_steps)
    return _document("stereo", doc["medium"], medium, steps, doc, metrics)


def _verge_steps(recorded: Any, asked: int | None) -> int | None:
    """The verge position of a stereo document or curve: the recorded one unless only ``asked``
    says (and they agree).

    Raises:
        ValueError: a recorded value that is not an integer, or one that disagrees.
    """
    if recorded is not None and (isinstance(recorded, bool) or not isinstance(recorded, int)):
        raise ValueError(f"field 'verge_steps' must be an integer (steps), got {recorded!r}")
    if asked is not None and (isinstance(asked, bool) or not isinstance(asked, int)):
        raise ValueError(f"the verge position must be an integer (steps), got {asked!r}")
    if recorded is not None and asked is not None and recorded != asked:
        raise ValueError(
            f"field 'verge_steps' says {recorded} but verge position {asked} was asked for"
        )
    return recorded if recorded is not None else asked


def export_document(
    kind: str,
    parameters: dict[str, Any],
    fmt: str,
    path: str | Path,
    *,
    verge_steps: Any = None,
) -> None:
    """Write a stored document in a format (verged models and curves: json only).

    Args:
        kind: the version's kind.
        parameters: the version's document.
        fmt: "opencv", "ros", "kalibr" or "json".
        path: the file (ros: the folder) to write.
        verge_steps: the version's verge position (its ``verge_steps``): a stereo json export
            carries it as the document's ``verge_steps`` (``read_document`` reads it back);
            opencv, ros and kalibr have no place for it (import takes it as an argument).
            Curves and verged models carry theirs in the document already.

    Raises:
        FormatError: a format that cannot hold the kind, or ``export_calibration``'s errors.
    """
    check_export(kind, fmt)
    if kind in JSON_ONLY_KINDS:
        json_format.export(parameters, Path(path))
        return
    if fmt == "json" and verge_steps is not None:
        parameters = {**parameters, "verge_steps": verge_steps}
    export_calibration(parameters, fmt, path)


def check_export(kind: str, fmt: str) -> None:
    """Refuse a format that cannot hold the kind (before anything is written).

    Raises:
        FormatError: a verged model or a curve in another format than json.
    """
    if kind in JSON_ONLY_KINDS and fmt != "json":
        raise FormatError(
            f"a {kind} exports as json only (opencv, ros and kalibr hold stereo calibrations)"
        )


def _document(
    kind: str,
    recorded: str | None,
    asked: str | None,
    verge_steps: Any,
    parameters: dict[str, Any],
    metrics: dict[str, Any],
) -> Document:
    """The document, its medium the recorded one unless only ``asked`` says (and they agree)."""
    if recorded is not None and asked is not None and recorded != asked:
        raise ValueError(f"field 'medium' says {recorded!r} but {asked!r} was asked for")
    medium = recorded or asked
    if medium is None:
        raise ValueError(f"the {kind} document does not say its medium: give --medium air|water")
    if medium not in MEDIA:
        raise ValueError(f"field 'medium' must be 'air' or 'water', got {medium!r}")
    return Document(
        kind=kind,
        medium=medium,
        verge_steps=verge_steps,
        parameters=parameters,
        metrics=metrics,
    )


def _json_object(path: Path) -> dict[str, Any] | None:
    """The file's JSON object, or None when it is not JSON (another format's loader says why)."""
    text = read_text(path)
    if not text.lstrip().startswith("{"):
        return None
    try:
        data = json.loads(text)
    except json.JSONDecodeError:
        return None
    return data if isinstance(data, dict) else None
