"""Auto-verge: the verge position the calibration data recommends for a target distance.

**Candidates** are the symmetric verge positions S (both steppers at S) that have a calibration
the live pipeline can use there, for the rig and medium in use: a stereo version that is
``approved`` or ``active`` made at S, or any S inside the active verged model's calibrated
positions; a position outside either axis's soft limits is left out.

**Figures**: the range error expected at each candidate, as rows of
``backend.stereo.sensitivity`` (verge position, distance, range error in percent), either given
with the request (a measured table, e.g. from ranging known objects) or taken from the store:
a stereo version's ``uncertainty.range_error`` (the 1-sigma range error of the chessboard
calibration, unsigned) and, for the calibrated positions of the verged model that no stereo
version covers, its leave-one-position-out cross-validation (the signed range error of the
model's prediction there: pessimistic, it is what the model does away from its data).
``recommend_verge`` then interpolates each position's error at the distance (never
extrapolating) and picks the smallest ``|error|``.

**Which calibration then**: nothing is activated here. The live pipeline uses the active
versions (``backend.live.calibration.choose_calibration``); the plan says which one it will use at
the recommended position, and lists the approved but not active versions made exactly there:
activating one is lab staff's decision, so it is reported, never done silently.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from backend.calibration.verged import VergedModel
from backend.live.calibration import (
    LiveCalibration,
    StoredDocument,
    choose_calibration,
    document_position,
)
from backend.stereo.sensitivity import (
    ErrorRow,
    ErrorTableError,
    RecommendationError,
    VergeRecommendation,
    recommend_verge,
)
from calib_store import versions
from calib_store.db import Store, StoreError

USABLE_STATES = ("approved", "active")
"""States of a stereo version that make its position a candidate."""


class AutoVergeError(ValueError):
    """No position can be recommended (``no_candidates``: the store has no calibration to use)."""

    def __init__(self, message: str, *, no_candidates: bool = False) -> None:
        super().__init__(message)
        self.no_candidates = no_candidates


@dataclass(frozen=True)
class StoredVersion:
    """A stereo version of the rig and medium, as auto-verge needs it.

    Attributes:
        version_id: its id in the store.
        state: ``approved`` or ``active``.
        verge_steps: its ``verge_steps`` JSON (None, an integer or a list).
        parameters: the calibration document.
    """

    version_id: int
    state: str
    verge_steps: Any
    parameters: dict[str, Any]


@dataclass(frozen=True)
class Candidate:
    """A verge position auto-verge may choose, and what calibrates it.

    Attributes:
        verge_steps: the position S, steps.
        source: ``"stereo version 4 (active)"``, ``"verged model 7"``.
        version_id: that version's id.
    """

    verge_steps: int
    source: str
    version_id: int


@dataclass(frozen=True)
class AutoVergePlan:
    """Where to verge for a distance and what the pipeline will use there.

    Attributes:
        distance_m: the target distance, metres.
        medium: the calibration slot, ``air`` or ``water``.
        recommendation: ``recommend_verge``'s answer (position, expected error, runner-up).
        figures: ``"request"`` (a table given with the request) or ``"store"``.
        candidates: the positions considered, with their calibration.
        refused: positions left out, with why.
        calibration: what the live pipeline will use at the recommended position.
        not_active: approved versions made exactly there that are not active (lab staff may
            activate one; nothing is activated here).
    """

    distance_m: float
    medium: str
    recommendation: VergeRecommendation
    figures: str
    candidates: tuple[Candidate, ...]
    refused: tuple[tuple[int, str], ...]
    calibration: LiveCalibration
    not_active: tuple[int, ...]

    @property
    def verge_steps(self) -> int:
        """The recommended symmetric verge position, steps."""
        return self.recommendation.verge_steps

    def as_dict(self) -> dict[str, Any]:
        """JSON form."""
        rec = self.recommendation.to_dict()
        notes = [
            f"stereo version {v} was made at S={self.verge_steps} but is approved, not active: "
            f"the pipeline uses {self.calibration.how} ({self.calibration.key}) until lab staff "
            "activate it"
            for v in self.not_active
        ]
        return {
            "distance_m": self.distance_m,
            "medium": self.medium,
            "verge_steps": self.verge_steps,
            "expected_error_percent": rec["expected_error_percent"],
            "best": _estimate_dict(rec["best"]),
            "runner_up": None if rec["runner_up"] is None else _estimate_dict(rec["runner_up"]),
            "figures": self.figures,
            "candidates": [
                {"verge_steps": c.verge_steps, "source": c.source, "version_id": c.version_id}
                for c in self.candidates
            ],
            "refused": [{"verge_steps": s, "reason": why} for s, why in self.refused],
            "calibration": self.calibration.as_dict(),
            "not_active": list(self.not_active),
            "notes": notes,
        }


def _estimate_dict(estimate: dict[str, Any]) -> dict[str, Any]:
    """A position estimate's JSON form with each row's ``line``: its number in the request's
    table (1 = first), or None for a row taken from the store (``ErrorRow.line`` 0)."""
    rows = [{**row, "line": row["line"] or None} for row in estimate["rows"]]
    return {**estimate, "rows": rows}


def candidates(
    stereo: Sequence[StoredVersion],
    verged: StoredDocument | None,
    limits: tuple[tuple[int, int], tuple[int, int]],
) -> tuple[tuple[Candidate, ...], tuple[tuple[int, str], ...]]:
    """The candidate positions (see the module doc) and those left out by the soft limits.

    Args:
        stereo: the approved and active stereo versions of the rig and medium.
        verged: the active verged model, or None.
        limits: ((left min, left max), (right min, right max)) soft limits, steps.

    Returns:
        (candidates by position, one per position: an exact stereo version before the model,
        the active one before an approved one, then the newest; refused (position, reason)).
    """
    lo = max(limits[0][0], limits[1][0])
    hi = min(limits[0][1], limits[1][1])
    found: dict[int, Candidate] = {}
    ranked = sorted(stereo, key=lambda v: (v.state == "active", v.version_id), reverse=True)
    for version in ranked:
        s = document_position(version.verge_steps)
        if s is not None and version.state in USABLE_STATES and s not in found:
            found[s] = Candidate(
                s, f"stereo version {version.version_id} ({version.state})", version.version_id
            )
    if verged is not None:
        positions = _model_positions(verged)
        if positions:
            for s in range(min(positions), max(positions) + 1):
                found.setdefault(
                    s, Candidate(s, f"verged model {verged.version_id}", verged.version_id)
                )
    inside = tuple(found[s] for s in sorted(found) if lo <= s <= hi)
    refused = tuple(
        (s, f"outside the soft limits [{lo}, {hi}] of both axes")
        for s in sorted(found)
        if not lo <= s <= hi
    )
    return inside, refused


def store_figures(
    chosen: Sequence[Candidate], stereo: Sequence[StoredVersion], verged: StoredDocument | None
) -> tuple[ErrorRow, ...]:
    """Expected range errors of the candidates from their documents (see the module doc)."""
    by_id = {v.version_id: v for v in stereo}
    rows: list[ErrorRow] = []
    model_rows = _cross_validation_rows(verged) if verged is not None else {}
    for candidate in chosen:
        version = by_id.get(candidate.version_id)
        if version is not None and candidate.source.startswith("stereo"):
            rows.extend(_uncertainty_rows(candidate.verge_steps, version.parameters))
        else:
            rows.extend(model_rows.get(candidate.verge_steps, ()))
    return tuple(rows)


def plan_auto_verge(
    distance_m: float,
    *,
    medium: str,
    stereo: Sequence[StoredVersion],
    active_stereo: StoredDocument | None,
    verged: StoredDocument | None,
    limits: tuple[tuple[int, int], tuple[int, int]],
    table: Iterable[ErrorRow] | None = None,
) -> AutoVergePlan:
    """The recommended position for ``distance_m`` and the calibration the pipeline will use.

    Args:
        distance_m: the target distance, metres (> 0).
        medium: the calibration slot.
        stereo: the approved and active stereo versions of the rig and medium.
        active_stereo: the active one of them (the pipeline's), or None.
        verged: the active verged model, or None.
        limits: the soft limits of both axes, steps.
        table: measured range errors given with the request; None: the documents' figures.

    Raises:
        AutoVergeError: no candidate position, no figures for any candidate, a bad distance or
            a malformed table, or no candidate measured around the distance.
    """
    if not (math.isfinite(distance_m) and distance_m > 0.0):
        raise AutoVergeError(f"the target distance must be > 0 m, got {distance_m:g}")
    chosen, refused = candidates(stereo, verged, limits)
    if not chosen:
        why = "; ".join(f"S={s}: {r}" for s, r in refused)
        raise AutoVergeError(
            f"no verge position has an approved or active {medium} stereo calibration or an "
            f"active verged model to use" + (f" ({why})" if why else ""),
            no_candidates=True,
        )
    positions = {c.verge_steps for c in chosen}
    refused_list = list(refused)
    if table is None:
        rows = store_figures(chosen, stereo, verged)
        figures = "store"
    else:
        given = tuple(table)
        rows, figures = tuple(r for r in given if r.verge_steps in positions), "request"
        limited = {p for p, _ in refused}
        for s in sorted({r.verge_steps for r in given} - positions - limited):
            refused_list.append((s, f"no approved or active {medium} calibration at S={s}"))
    covered = {r.verge_steps for r in rows}
    for c in chosen:
        if c.verge_steps not in covered:
            refused_list.append((c.verge_steps, f"no range-error figures ({c.source})"))
    if not rows:
        raise AutoVergeError(
            "no range-error figures for any candidate position "
            f"({', '.join(str(c.verge_steps) for c in chosen)}): give a measured table"
        )
    try:
        recommendation = recommend_verge(rows, distance_m)
    except (RecommendationError, ErrorTableError) as exc:
        raise AutoVergeError(str(exc)) from None
    s = recommendation.verge_steps
    calibration = choose_calibration(s, stereo=active_stereo, verged=verged)
    not_active = tuple(
        v.version_id
        for v in sorted(stereo, key=lambda v: v.version_id)
        if v.state == "approved"
        and document_position(v.verge_steps) == s
        and calibration.version_ids != (v.version_id,)
    )
    return AutoVergePlan(
        distance_m=float(distance_m),
        medium=medium,
        recommendation=recommendation,
        figures=figures,
        candidates=chosen,
        refused=tuple(sorted({*refused_list, *recommendation.refused})),
        calibration=calibration,
        not_active=not_active,
    )


def load_plan_inputs(
    store: Store, rig: str, medium: str
) -> tuple[list[StoredVersion], StoredDocument | None, StoredDocument | None]:
    """The approved/active stereo versions, the active stereo one and the active verged model.

    A rig the store does not know has none of them.
    """
    with store.sessions() as session:
        try:
            versions.get_rig(session, rig)
        except StoreError:
            return [], None, None
        stereo = [
            StoredVersion(v.id, v.state, v.verge_steps, dict(v.parameters))
            for v in versions.list_versions(session, rig=rig, kind="stereo", medium=medium)
            if v.state in USABLE_STATES
        ]
        models = versions.list_versions(
            session, rig=rig, kind="verged_model", medium=medium, state="active"
        )
        verged = (
            None
            if not models
            else StoredDocument(models[-1].id, models[-1].verge_steps, dict(models[-1].parameters))
        )
    active = [v for v in stereo if v.state == "active"]
    active_doc = (
        None
        if not active
        else StoredDocument(active[-1].version_id, active[-1].verge_steps, active[-1].parameters)
    )
    return stereo, active_doc, verged


def _model_positions(verged: StoredDocument) -> list[int]:
    try:
        return [int(p) for p in VergedModel.from_dict(verged.parameters).positions]
    except ValueError:
        return []


def _uncertainty_rows(s: int, parameters: dict[str, Any]) -> list[ErrorRow]:
    """(S, distance, 1-sigma percent) rows of a chessboard calibration's uncertainty block."""
    try:
        table = parameters["uncertainty"]["range_error"]
        rows = [ErrorRow(s, float(r["distance_m"]), float(r["percent"])) for r in table]
    except (KeyError, TypeError, ValueError):
        return []
    return [r for r in rows if math.isfinite(r.range_error_percent) and r.distance_m > 0.0]


def _cross_validation_rows(verged: StoredDocument) -> dict[int, list[ErrorRow]]:
    """Per calibrated position, the signed range error (%) of the model's held-out prediction."""
    try:
        model = VergedModel.from_dict(verged.parameters)
    except ValueError:
        return {}
    out: dict[int, list[ErrorRow]] = {}
    for fold in model.cross_validation:
        out[fold.verge_steps] = [
            ErrorRow(fold.verge_steps, float(r.distance), 100.0 * r.error / r.distance)
            for r in fold.comparison.range_error
        ]
    return out
