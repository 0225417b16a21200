"""End to end on the simulated rig in water: the live disparity gives the objects' true ranges."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from backend.live import LivePipeline, LiveSettings, store_loader
from backend.live.settings import CloudSettings, MatcherSettings
from backend.stereo.rectify import rectification
from backend.stereo.triangulate import triangulate_rectified
from calib_store import versions
from calib_store.db import Store, open_store
from hw.cameras import open_source
from hw.cameras.sim import SimSource
from hw.sim.geometry import apply, invert
from tests.backend.live.helpers import water_doc_from_truth
from tests.backend.stereo.test_measure_scene import near_surface_range

URL = "sim://?target=scene&medium=water&scale=0.25"
TOLERANCE = 0.03
"""Relative range error allowed at quarter size in water (measured, seed 0: 0.0-0.34 %)."""

WINDOW = 2
"""Half side of the window whose median disparity is taken, pixels."""


@pytest.fixture
def store(tmp_path: Path) -> Iterator[Store]:
    store = open_store(tmp_path / "var")
    yield store
    store.close()


def test_ranges_at_the_tank_objects_in_water(store: Store) -> None:
    with open_source(URL) as source:
        assert isinstance(source, SimSource)
        source.read()  # the truth describes the rig as it rendered
        truth: dict[str, Any] = source.rig.truth()
        with store.transaction() as session:
            version = versions.save_version(
                session,
                "sim",
                "stereo",
                "water",
                water_doc_from_truth(truth),
                created_by="lab",
                verge_steps=truth["verge_steps"],
            )
            versions.activate(session, version, by="lab", approve=True)
        pipeline = LivePipeline(
            source.read,
            store_loader(store, "sim", "water"),
            settings=LiveSettings(
                matcher=MatcherSettings(range_m=(0.8, 6.0)), cloud=CloudSettings(step=1)
            ),
        )
        pipeline.start()
        try:
            result = pipeline.wait_result(after=1, timeout=120)  # the second pair: maps cached
        finally:
            pipeline.stop()
        assert result is not None and result.error is None
        assert result.calibration.how == "exact" and result.rectified
        assert result.disparity is not None and result.disparity_bgr is not None
        assert result.cloud is not None and len(result.cloud.points_m) > 1000
        model = result.calibration.model
        assert model is not None and model.refractive
        rect = rectification(model)
        T_mount_left = invert(source.rig.T_cam_mount("left"))  # type: ignore[attr-defined]
        errors = []
        for obj in truth["objects"]:
            point = np.array(obj["position_m"])
            raw = source.rig.project("left", apply(T_mount_left, point[None]))  # type: ignore[attr-defined]
            ((x, y),) = rect.rectify_left_points(raw, model)
            col, row = round(x), round(y)
            window = result.disparity[
                row - WINDOW : row + WINDOW + 1, col - WINDOW : col + WINDOW + 1
            ]
            d = float(np.nanmedian(window))
            measured = triangulate_rectified(
                model, np.array([float(col)]), np.array([float(row)]), np.array([d])
            )[0]
            expected = near_surface_range(obj, point)
            error = (float(np.linalg.norm(measured)) - expected) / expected
            errors.append(error)
            print(f"{obj['name']:>9}: d {d:6.2f} px, range error {100 * error:+.2f} %")
            assert abs(error) < TOLERANCE, obj["name"]
        assert len(errors) == 5
