"""The "spot" target: the empty tank first (the background), then a white ball per view."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from backend.calibration.curve import locate_target
from hw.sim import SimError, SimRig, capture
from hw.sim.simulator import SPOT_DISTANCE_M

SCALE = 0.25


@pytest.mark.parametrize("medium", ["air", "water"])
def test_the_ball_is_where_the_truth_says(medium: str) -> None:
    sim = SimRig(medium=medium, target="spot", image_scale=SCALE, seed=2)
    assert sim.view_truth() == {"objects": [], "spot": None}
    empty = sim.render()
    w, h = sim.image_size
    for _ in range(3):
        sim.next_view()
        truth = sim.view_truth()
        spot = truth["spot"]
        assert SPOT_DISTANCE_M[0] <= spot["distance_m"] <= SPOT_DISTANCE_M[1]
        assert spot["position_m"][2] == spot["distance_m"]
        (ball,) = truth["objects"]
        assert ball["kind"] == "ball" and ball["z_m"] == pytest.approx(spot["distance_m"])
        assert ball["radius_m"] == spot["radius_m"]
        for side, image, background in zip(("left", "right"), sim.render(), empty, strict=True):
            x, y = spot[f"pixel_{side}"]
            assert 0 < x < w - 1 and 0 < y < h - 1
            found = locate_target(image, background)
            assert not found.touches_border
            # the centroid of a sphere's image sits a little off its centre's projection (the
            # perspective of a ball, its shading); at quarter size under half a pixel
            assert math.dist(found.centroid_px, (x, y)) < 0.5, (side, found.centroid_px, (x, y))
        assert spot["pixel_left"][0] > spot["pixel_right"][0]  # positive disparity


def test_show_spot_places_and_removes_the_ball() -> None:
    sim = SimRig(target="spot", image_scale=SCALE, seed=4)
    empty_left = sim.render_side("left").astype(np.float64)
    sim.show_spot(np.array([0.1, -0.05, 1.5]))
    spot = sim.view_truth()["spot"]
    assert spot["distance_m"] == 1.5 and spot["position_m"] == [0.1, -0.05, 1.5]
    fx = sim.cameras["left"].K[0, 0]
    cx = sim.cameras["left"].K[0, 2]
    assert spot["pixel_left"][0] == pytest.approx(cx + fx * 0.1 / 1.5, abs=2.0)
    sim.show_spot(None)
    assert sim.view_truth()["spot"] is None
    again = sim.render_side("left").astype(np.float64)
    # the same empty tank, only the sensor noise differs (two 1-DN draws: sigma sqrt(2))
    assert np.std(again - empty_left) == pytest.approx(math.sqrt(2.0), rel=0.15)
    with pytest.raises(SimError, match="show_spot needs target 'spot'"):
        SimRig(target="pipes", image_scale=SCALE).show_spot(None)


def test_views_are_reproducible_and_differ() -> None:
    def positions(seed: int) -> list[list[float]]:
        sim = SimRig(target="spot", image_scale=SCALE, seed=seed)
        out = []
        for _ in range(4):
            sim.next_view()
            out.append(sim.view_truth()["spot"]["position_m"])
        return out

    first = positions(9)
    assert positions(9) == first
    assert len({round(p[2], 6) for p in first}) == 4


def test_capture_writes_the_background_as_view_0001(tmp_path: Path) -> None:
    capture(tmp_path, target="spot", pairs=3, image_scale=SCALE, supersample=1, seed=3)
    truth = json.loads((tmp_path / "truth.json").read_text())
    assert truth["target"] == "spot"
    views = truth["views"]
    assert views[0]["spot"] is None and views[0]["objects"] == []
    assert all(v["spot"]["distance_m"] > 0 for v in views[1:])
    assert (tmp_path / "left" / "0001.png").is_file()
