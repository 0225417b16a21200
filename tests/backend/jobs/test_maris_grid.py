"""A maris job keeps the grid of J it searched, and the grid's minimum is the job's answer.

The dashboard draws the version's ``underwater.grid`` as a heat map with the job's dK1, dK2 marked
(``frontend/src/calibrate/jobs``): the smallest evaluated cell must be the job's best cell, and
the job's dK1, dK2 (the paraboloid refined around that cell, or the cell itself) must sit within
one grid step of it, J there no larger than the cell's, and be the correction the saved model
carries (k1, k2 of both cameras). The job runs in this process (``run_kind``, as its worker does)
on two small simulated pipe pairs in water, from the simulator's true in-air calibration.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from backend.calibration.documents import document_from_dict
from backend.jobs.kinds import run_kind
from backend.jobs.underwater import UnderwaterInputs
from backend.jobs.uploads import store_upload
from calib_store import jobs, versions
from calib_store.db import open_store
from hw.sim import capture
from tests.backend.jobs.jobs_app import zip_tree

pytestmark = pytest.mark.slow

STEP = 0.03
"""A coarse grid (11 x 11 over [0, 0.3]) keeps the search short; the job's rules are the same."""


def true_air_doc(truth: dict[str, Any]) -> dict[str, Any]:
    """The simulator's true in-air calibration of a render (its ``truth.json``), a stereo doc."""
    return {
        "kind": "stereo",
        "model": "pinhole",
        "medium": "air",
        "image_size": truth["left"]["image_size"],
        "left": {"K": truth["left"]["K"], "dist": truth["left"]["dist"], "rms_px": 0.0},
        "right": {"K": truth["right"]["K"], "dist": truth["right"]["dist"], "rms_px": 0.0},
        "R": truth["R"],
        "T": truth["T"],
        "verge_steps": 0,
    }


@pytest.fixture(scope="module")
def pipes(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two pipe pairs in water with their label images (rendered once for both searches)."""
    folder = tmp_path_factory.mktemp("maris_grid") / "pipes"
    capture(folder, seed=1, image_scale=0.5, supersample=1, target="pipes", pairs=2, medium="water")
    return folder


@pytest.mark.parametrize("search", ["fast", "exhaustive"])
def test_the_grids_minimum_is_the_jobs_dk1_dk2(tmp_path: Path, pipes: Path, search: str) -> None:
    truth = json.loads((pipes / "truth.json").read_text(encoding="utf-8"))
    store = open_store(tmp_path / "data")
    try:
        dataset = store_upload(store, zip_tree(pipes), max_bytes=2**26).dataset_id
        doc = document_from_dict(true_air_doc(truth))
        with store.transaction() as session:
            saved = versions.save_version(
                session, "tank", doc.kind, doc.medium, doc.parameters, created_by="ann"
            )
            air = saved.id
            inputs = UnderwaterInputs(air, "maris", dataset, search=search, dk_step=STEP)
            job_id = jobs.create_job(session, "underwater", inputs.__dict__, created_by="ann").id
            jobs.start_job(session, job_id)
        version_id = run_kind(store, job_id, lambda stage, fraction: None)
        with store.sessions() as session:
            version = versions.get_version(session, version_id)
            parameters, air_doc = version.parameters, versions.get_version(session, air).parameters
    finally:
        store.close()

    details = parameters["underwater"]
    grid = details["grid"]
    dk1_axis, dk2_axis = np.array(grid["dk1"]), np.array(grid["dk2"])
    assert len(dk1_axis) == len(dk2_axis) == 11 and dk1_axis[1] - dk1_axis[0] == pytest.approx(STEP)
    j = np.array([[math.nan if v is None else v for v in row] for row in grid["j_m"]])
    assert j.shape == (11, 11)
    evaluated = int(np.sum(~np.isnan(j)))
    assert evaluated == 121 if search == "exhaustive" else 0 < evaluated < 121
    # the grid's smallest cell is the job's best cell ...
    i, k = np.unravel_index(np.nanargmin(j), j.shape)
    assert [int(i), int(k)] == details["best_cell"]
    assert [dk1_axis[i], dk2_axis[k]] == pytest.approx(details["best_cell_dk"])
    assert float(j[i, k]) == pytest.approx(details["j_best_cell_m"], rel=1e-12)
    # ... and the job's dK1, dK2 lie within a step of it, no worse than it
    if details["refinement"] == "paraboloid":
        assert abs(details["dk1"] - dk1_axis[i]) <= STEP + 1e-12
        assert abs(details["dk2"] - dk2_axis[k]) <= STEP + 1e-12
        assert details["j_best_m"] <= details["j_best_cell_m"] + 1e-12
    else:
        assert [details["dk1"], details["dk2"]] == pytest.approx(details["best_cell_dk"])
        assert details["j_best_m"] == pytest.approx(details["j_best_cell_m"])
    assert details["j_best_m"] <= details["j_zero_m"]
    # the saved model carries that correction
    for side in ("left", "right"):
        k1, k2 = parameters[side]["dist"][:2]
        assert k1 == pytest.approx(air_doc[side]["dist"][0] + details["dk1"], abs=1e-12)
        assert k2 == pytest.approx(air_doc[side]["dist"][1] + details["dk2"], abs=1e-12)
