"""Which calibration the live pipeline uses: the rules on a real SQLite store."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from backend.calibration.verged import VergedModel
from backend.live.calibration import (
    StoredDocument,
    choose_calibration,
    document_position,
    load_calibration,
    store_loader,
    verge_position,
)
from backend.stereo.calib_file import stereo_model_from_dict
from calib_store import versions
from calib_store.db import Store, open_store
from tests.backend.calibration.test_verged import write_verged_model
from tests.calib_store.store_docs import stereo_doc

RIG = "tank"


@pytest.fixture
def store(tmp_path: Path) -> Iterator[Store]:
    store = open_store(tmp_path / "var")
    yield store
    store.close()


@pytest.fixture
def verged_doc(tmp_path: Path) -> dict[str, Any]:
    """A verged model fitted at S = -3..0 (air, 646x482)."""
    data: dict[str, Any] = json.loads(write_verged_model(tmp_path / "verged.json").read_text())
    return data


def save(
    store: Store,
    kind: str,
    doc: dict[str, Any],
    *,
    verge_steps: Any = None,
    medium: str = "air",
    activate: bool = True,
) -> int:
    with store.transaction() as session:
        version = versions.save_version(
            session, RIG, kind, medium, doc, created_by="lab", verge_steps=verge_steps
        )
        if activate:
            versions.activate(session, version, by="lab", approve=True)
        return version.id


def test_exact_version_at_its_position(store: Store, verged_doc: dict[str, Any]) -> None:
    stereo_id = save(store, "stereo", stereo_doc(), verge_steps=0)
    save(store, "verged_model", verged_doc, verge_steps=[-3, -2, -1, 0])
    chosen = load_calibration(store, RIG, "air", 0)
    assert chosen.how == "exact"
    assert chosen.version_ids == (stereo_id,)
    assert chosen.key == f"v{stereo_id}"
    assert chosen.warnings == ()
    assert chosen.model == stereo_model_from_dict(stereo_doc())


def test_verged_prediction_elsewhere(store: Store, verged_doc: dict[str, Any]) -> None:
    save(store, "stereo", stereo_doc(), verge_steps=0)
    verged_id = save(store, "verged_model", verged_doc, verge_steps=[-3, -2, -1, 0])
    chosen = load_calibration(store, RIG, "air", -2)
    assert chosen.how == "predicted"
    assert chosen.version_ids == (verged_id,)
    assert chosen.key == f"v{verged_id}@S=-2"
    assert chosen.warnings == ()
    prediction = VergedModel.from_dict(verged_doc).predict(-2)
    assert chosen.model is not None
    np.testing.assert_allclose(chosen.model.R_right_left, prediction.R_right_left, atol=1e-12)
    np.testing.assert_allclose(chosen.model.T_right_left, prediction.T_right_left, atol=1e-12)


def test_extrapolation_only_when_asked(store: Store, verged_doc: dict[str, Any]) -> None:
    stereo_id = save(store, "stereo", stereo_doc(), verge_steps=0)
    verged_id = save(store, "verged_model", verged_doc, verge_steps=[-3, -2, -1, 0])
    refused = load_calibration(store, RIG, "air", -5)
    assert refused.how == "other_position"
    assert refused.version_ids == (stereo_id,)
    assert "outside the calibrated range" in refused.warnings[0]
    assert refused.warnings[1] == f"calibration for S=0 used at S=-5 (version {stereo_id})"
    asked = load_calibration(store, RIG, "air", -5, allow_extrapolation=True)
    assert asked.how == "predicted" and asked.version_ids == (verged_id,)
    assert asked.warnings == (
        f"verged model version {verged_id} extrapolated to S=-5 (calibrated positions "
        "[-3, -2, -1, 0])",
    )


def test_other_position_is_flagged(store: Store) -> None:
    stereo_id = save(store, "stereo", stereo_doc(), verge_steps=0)
    chosen = load_calibration(store, RIG, "air", -2)
    assert chosen.how == "other_position"
    assert chosen.warnings == (f"calibration for S=0 used at S=-2 (version {stereo_id})",)
    unknown = load_calibration(store, RIG, "air", None)
    assert unknown.how == "other_position"
    assert unknown.warnings == (
        f"calibration for S=0 used at an unknown position (version {stereo_id})",
    )


def test_version_without_a_position(store: Store) -> None:
    stereo_id = save(store, "stereo", stereo_doc(), verge_steps=None)
    chosen = load_calibration(store, RIG, "air", 0)
    assert chosen.how == "other_position"
    assert chosen.warnings == (
        f"calibration for no recorded position used at S=0 (version {stereo_id})",
    )


def test_none_without_an_active_calibration(store: Store) -> None:
    fresh = load_calibration(store, RIG, "air", 0)  # a fresh store: no rig yet
    assert fresh.how == "none" and fresh.warnings == ("no active calibration: raw images only",)
    save(store, "stereo", stereo_doc(), verge_steps=0, activate=False)  # a draft only
    save(store, "stereo", stereo_doc(medium="water"), verge_steps=0, medium="water")
    chosen = load_calibration(store, RIG, "air", 0)
    assert chosen.how == "none" and chosen.model is None and chosen.key == "none"
    assert chosen.warnings == ("no active calibration: raw images only",)
    assert load_calibration(store, RIG, "water", 0).how == "exact"


def test_a_new_activation_is_seen(store: Store) -> None:
    loader = store_loader(store, RIG, "air")
    first = save(store, "stereo", stereo_doc(), verge_steps=0)
    assert loader(-2, False).how == "other_position"
    second = save(store, "stereo", stereo_doc(baseline_m=0.11), verge_steps=-2)
    chosen = loader(-2, False)
    assert chosen.how == "exact" and chosen.version_ids == (second,) and second != first
    assert chosen.model is not None and chosen.model.baseline_m == pytest.approx(0.11)


def test_malformed_documents_are_skipped_with_a_warning(verged_doc: dict[str, Any]) -> None:
    bad = stereo_doc()
    del bad["R"]
    chosen = choose_calibration(
        0,
        stereo=StoredDocument(3, 0, bad),
        verged=StoredDocument(4, [-3, 0], {"kind": "verged_model"}),
    )
    assert chosen.how == "none"
    assert chosen.warnings[0].startswith("stereo version 3 is unusable: ")
    assert "'R'" in chosen.warnings[0]
    assert chosen.warnings[1].startswith("verged model version 4 is unusable: malformed")
    good = choose_calibration(
        -1, stereo=StoredDocument(3, 0, bad), verged=StoredDocument(4, [-3, 0], verged_doc)
    )
    assert good.how == "predicted" and len(good.warnings) == 1


def test_positions() -> None:
    assert verge_position((-2, -2)) == -2
    assert verge_position((-2, -1)) is None
    assert verge_position(None) is None
    assert document_position(-2) == -2
    assert document_position([-2, -2]) == -2
    assert document_position([-3, -2]) is None
    assert document_position(None) is None
    assert document_position(True) is None
    assert document_position(2.0) == 2


def test_another_rig_in_the_store_is_named(store: Store) -> None:
    save(store, "stereo", stereo_doc(), verge_steps=0)  # rig "tank" calibrated, "default" not
    chosen = load_calibration(store, "default", "air", 0)
    assert chosen.how == "none"
    assert chosen.warnings == (
        "no active calibration: raw images only (no rig 'default' in the store; its rigs: tank)",
    )
