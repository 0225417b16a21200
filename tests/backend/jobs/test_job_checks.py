"""The kinds' input checks on a real store file, without the app: what each refuses and why.

The versions are one plain pinhole stereo calibration (no per-view metrics) saved as air, as
water, and with ports; the datasets are real files (one tiny PNG per image). Fast: no image is
decoded, nothing is solved.
"""

from __future__ import annotations

import copy
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from backend.calibration.documents import document_from_dict
from backend.jobs.curve import CurveInputs
from backend.jobs.inputs import JobInputError, pair_names
from backend.jobs.kinds import KINDS, check_inputs
from backend.jobs.underwater import UnderwaterInputs
from backend.jobs.verged import VergedInputs
from calib_store import blobs, versions
from calib_store.db import Store, open_store

PNG = cv2.imencode(".png", np.zeros((4, 4), np.uint8))[1].tobytes()


@pytest.fixture
def store(tmp_path: Path) -> Iterator[Store]:
    store = open_store(tmp_path)
    yield store
    store.close()


@pytest.fixture
def ids(store: Store) -> dict[str, int]:
    """Versions (air, water, ported) and datasets (3 pairs, 2 pairs) by name."""
    K = [[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]]
    camera = {"K": K, "dist": [-0.1, 0.05, 0.0, 0.0, 0.0], "rms_px": 0.2}
    doc = document_from_dict(
        {
            "kind": "stereo",
            "model": "pinhole",
            "medium": "air",
            "image_size": [640, 480],
            "left": camera,
            "right": camera,
            "R": np.eye(3).tolist(),
            "T": [-0.29, 0.0, 0.0],
        }
    )
    ported = copy.deepcopy(doc.parameters)
    ported["model"] = "refractive"
    for side in ("left", "right"):
        ported[side]["port"] = {
            "distance_m": 0.03,
            "thickness_m": 0.008,
            "n_glass": 1.49,
            "n_water": 1.333,
        }
    water = {**doc.parameters, "medium": "water"}
    out: dict[str, int] = {}
    with store.transaction() as session:
        for name, medium, parameters in (
            ("air", "air", doc.parameters),
            ("water", "water", water),
            ("ported", "water", {**ported, "medium": "water"}),
        ):
            out[name] = versions.save_version(
                session, "tank", "stereo", medium, parameters, created_by="ann"
            ).id
        for name, pairs in (("three", 3), ("two", 2), ("four", 4)):
            files = {f"{side}/{k:04d}.png": PNG for k in range(pairs) for side in ("left", "right")}
            out[name] = blobs.put_dataset(session, store.blobs_dir, files).id
    return out


def refusal(store: Store, kind: str, inputs: Any) -> JobInputError:
    """The ``JobInputError`` the kind's check raises on ``inputs``."""
    with store.sessions() as session, pytest.raises(JobInputError) as caught:
        check_inputs(session, kind, inputs)
    return caught.value


def test_every_kind_is_registered() -> None:
    assert set(KINDS) == {"stereo", "verged", "underwater", "curve"}


def test_pair_names_come_from_the_file_names(store: Store, ids: dict[str, int]) -> None:
    from calib_store.models import Dataset

    with store.sessions() as session:
        dataset = session.get(Dataset, ids["three"])
        assert dataset is not None
        assert pair_names(dataset) == ["0000", "0001", "0002"]
        with pytest.raises(JobInputError, match="holds 3 image pair"):
            pair_names(dataset, at_least=4)


def test_underwater_checks(store: Store, ids: dict[str, int]) -> None:
    air, water, ported = ids["air"], ids["water"], ids["ported"]
    base = UnderwaterInputs(air=air, method="scale")
    with store.sessions() as session:
        check_inputs(session, "underwater", base)  # fine
    cases = [
        (UnderwaterInputs(air=water, method="scale"), "air", "is a water calibration"),
        (UnderwaterInputs(air=999, method="scale"), "air", "no version 999"),
        (UnderwaterInputs(air=air, method="scale", dataset=ids["three"]), "dataset", "no dataset"),
        (UnderwaterInputs(air=air, method="maris"), "dataset", "needs a dataset"),
        (
            UnderwaterInputs(air=air, method="refractive", dataset=ids["two"]),
            "dataset",
            "needs 3 or more",
        ),
        (
            UnderwaterInputs(air=air, method="refractive", port_from=water),
            "port_from",
            "has no ports",
        ),
        (
            UnderwaterInputs(air=air, method="refractive", port_from=ported, dataset=ids["three"]),
            "port_from",
            "not both",
        ),
    ]
    for inputs, field, message in cases:
        error = refusal(store, "underwater", inputs)
        assert (error.field, error.status) == (field, 422) and message in str(error), inputs
    assert refusal(store, "underwater", UnderwaterInputs(air=ported, method="scale")).field == "air"
    with store.sessions() as session:  # the ports of a refractive version on the air one
        check_inputs(session, "underwater", UnderwaterInputs(air, "refractive", port_from=ported))
        check_inputs(session, "underwater", UnderwaterInputs(air, "maris", dataset=ids["two"]))


def test_verged_checks(store: Store, ids: dict[str, int]) -> None:
    positions = [{"verge_steps": s, "dataset": ids["three"]} for s in (-2, -1, 0)]
    # the OpenCV file has no per-view metrics: not a chessboard calibration the solve can reuse
    error = refusal(store, "verged", VergedInputs(ids["air"], positions))
    assert error.field == "intrinsics" and "malformed stereo calibration" in str(error)
    error = refusal(store, "verged", VergedInputs(999, positions))
    assert error.field == "intrinsics" and "no version 999" in str(error)


def test_curve_checks(store: Store, ids: dict[str, int]) -> None:
    def curve(**changes: Any) -> CurveInputs:
        fields: dict[str, Any] = {
            "dataset": ids["four"],
            "background": "0000",
            "distances": {"0001": 1.0, "0002": 2.0, "0003": 3.0},
            "medium": "water",
            "verge_steps": None,
            "rig": "tank",
        }
        return CurveInputs(**{**fields, **changes})

    with store.sessions() as session:
        check_inputs(session, "curve", curve())
    assert "no pair '0009'" in str(refusal(store, "curve", curve(background="0009")))
    error = refusal(store, "curve", curve(distances={"0000": 1.0}))
    assert error.field == "distances" and "is the background" in str(error)
    error = refusal(store, "curve", curve(distances={"0001": 1.0, "0002": 2.0}))
    assert error.field == "distances" and "at least 3 target pairs" in str(error)
    error = refusal(store, "curve", curve(distances={"0001": 1.0, "0002": 1.0, "0003": 1.0}))
    assert error.field == "distances" and "at 1 distance(s)" in str(error)
    error = refusal(store, "curve", curve(dataset=999))
    assert (error.field, error.status) == ("dataset", 404)
