"""Auto-verge planning on documents: candidates, figures, the recommendation, what is reported."""

from __future__ import annotations

import pytest

from backend.live.calibration import StoredDocument
from backend.rig.auto_verge import (
    AutoVergeError,
    StoredVersion,
    candidates,
    plan_auto_verge,
    store_figures,
)
from backend.stereo.sensitivity import ErrorRow
from tests.backend.rig.docs import stereo_at, verged_model_doc

LIMITS = ((-8, 8), (-8, 8))
ACTIVE_0 = StoredVersion(1, "active", 0, stereo_at(0, {1.0: 0.5, 2.0: 1.0}))
APPROVED_M2 = StoredVersion(2, "approved", -2, stereo_at(-2, {1.0: 0.3, 2.0: 0.6}))
APPROVED_M4 = StoredVersion(3, "approved", [-4, -4], stereo_at(-4, {1.0: 0.2, 2.0: 0.9}))
STEREO = [ACTIVE_0, APPROVED_M2, APPROVED_M4]
ACTIVE_DOC = StoredDocument(1, 0, ACTIVE_0.parameters)


def plan(distance_m: float, **kwargs: object):  # type: ignore[no-untyped-def]
    args = {"medium": "water", "stereo": STEREO, "active_stereo": ACTIVE_DOC, "verged": None}
    args |= {"limits": LIMITS, **kwargs}
    return plan_auto_verge(distance_m, **args)  # type: ignore[arg-type]


def test_the_store_figures_pick_the_smallest_expected_error() -> None:
    # At 1.2 m: S=0 0.6 %, S=-2 0.36 %, S=-4 0.34 % (1-sigma, interpolated).
    result = plan(1.2)
    assert result.verge_steps == -4
    assert result.recommendation.best.error_percent == pytest.approx(0.34)
    assert result.recommendation.runner_up is not None
    assert result.recommendation.runner_up.verge_steps == -2
    assert result.figures == "store"
    # The pipeline keeps the active S=0 version there (flagged); version 3 waits for lab staff.
    assert result.calibration.how == "other_position"
    assert result.calibration.version_ids == (1,)
    assert result.not_active == (3,)
    body = result.as_dict()
    assert "approved, not active" in body["notes"][0]
    assert body["calibration"]["warnings"] == ["calibration for S=0 used at S=-4 (version 1)"]


def test_a_measured_table_overrides_and_positions_without_calibration_are_refused() -> None:
    table = [
        ErrorRow(0, 1.0, 2.0),
        ErrorRow(0, 2.0, 4.0),
        ErrorRow(-2, 1.0, 0.5),
        ErrorRow(-2, 2.0, 1.5),
        ErrorRow(-4, 1.0, -3.0),
        ErrorRow(-4, 2.0, 0.2),
        ErrorRow(2, 1.0, 0.0),
        ErrorRow(2, 2.0, 0.0),
    ]
    # At 1.5 m: S=0 +3.0 %, S=-2 +1.0 %, S=-4 -1.4 %, S=2 (0 %) has no calibration.
    result = plan(1.5, table=table)
    assert result.verge_steps == -2
    assert result.recommendation.best.error_percent == pytest.approx(1.0)
    assert result.figures == "request"
    assert (2, "no approved or active water calibration at S=2") in result.refused
    assert result.not_active == (2,)


def test_the_exact_active_version_is_used_at_its_position() -> None:
    result = plan(1.0, table=[ErrorRow(0, 1.0, 0.1), ErrorRow(-2, 1.0, 0.4)])
    assert result.verge_steps == 0
    assert result.calibration.how == "exact" and result.not_active == ()


def test_soft_limits_leave_positions_out() -> None:
    chosen, refused = candidates(STEREO, None, ((-3, 8), (-8, 8)))
    assert [c.verge_steps for c in chosen] == [-2, 0]
    assert refused == ((-4, "outside the soft limits [-3, 8] of both axes"),)
    assert plan(1.2, limits=((-3, 8), (-8, 8))).verge_steps == -2


def test_the_verged_models_range_and_its_cross_validation() -> None:
    model = StoredDocument(9, [-6, -5, -4], verged_model_doc([-6, -5, -4]))
    chosen, _ = candidates([ACTIVE_0], model, LIMITS)
    assert [(c.verge_steps, c.source) for c in chosen] == [
        (-6, "verged model 9"),
        (-5, "verged model 9"),
        (-4, "verged model 9"),
        (0, "stereo version 1 (active)"),
    ]
    rows = store_figures(chosen, [ACTIVE_0], model)
    assert {r.verge_steps for r in rows} == {-6, -5, -4, 0}
    assert all(r.range_error_percent != 0.0 for r in rows if r.verge_steps < 0)
    result = plan(1.0, stereo=[ACTIVE_0], verged=model)
    assert result.verge_steps == 0  # the chessboard's 0.5 % beats the model's held-out errors
    held_out = plan(1.0, stereo=[], active_stereo=None, verged=model)
    assert held_out.verge_steps in (-6, -5, -4)
    assert held_out.calibration.how == "predicted"
    assert held_out.calibration.version_ids == (9,)


def test_refusals_are_clear() -> None:
    with pytest.raises(AutoVergeError, match="no verge position has an approved or active water"):
        plan(1.0, stereo=[], active_stereo=None)
    with pytest.raises(AutoVergeError, match="refusing to extrapolate"):
        plan(4.0)
    with pytest.raises(AutoVergeError, match="must be > 0 m"):
        plan(0.0)
    with pytest.raises(AutoVergeError, match="appears twice"):
        plan(1.0, table=[ErrorRow(0, 1.0, 0.1), ErrorRow(0, 1.0, 0.2)])
    no_figures = StoredVersion(4, "active", 0, stereo_at(0, {}))
    with pytest.raises(AutoVergeError, match="no range-error figures"):
        plan(1.0, stereo=[no_figures])
    try:
        plan(1.0, stereo=[], active_stereo=None)
    except AutoVergeError as exc:
        assert exc.no_candidates
