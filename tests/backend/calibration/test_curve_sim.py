"""``vergecal calibrate curve`` end to end on the simulated rig in water (half size).

A white ball is rendered at 10 random places at 0.8-3.5 m that both cameras see whole, and at 3
places cut off by an image border (outside the common field of view); the manifest, the
backgrounds and the console script are the real ones.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from hw.sim import SimRig
from hw.sim.geometry import apply, invert

VERGECAL = Path(sys.executable).with_name("vergecal")
INSIDE_PAIRS = 10
# (depth m, camera whose border cuts the ball, image x of the ball's centre there, px)
EDGE = ((1.2, "right", 5.0), (2.0, "left", -4.0), (3.0, "right", 2.0))


def place_at_column(sim: SimRig, z: float, side: str, u: float) -> np.ndarray:
    """A left-frame ball centre at depth ``z`` on the left principal row whose image in camera
    ``side`` has x = ``u`` (negative: from the right border), by secant steps on its x."""
    w, _ = sim.image_size
    target = u if u >= 0 else w - 1 + u
    K = sim.cameras["left"].K
    T_mount_left = invert(sim.T_cam_mount("left"))

    def column(x: float) -> float:
        return float(sim.project(side, apply(T_mount_left, np.array([[x, 0.0, z]])))[0, 0])

    x0, x1 = -0.5 * z, 0.5 * z
    for _ in range(20):
        c0, c1 = column(x0), column(x1)
        if abs(c1 - target) < 1e-6:
            break
        x0, x1 = x1, x1 + (target - c1) * (x1 - x0) / (c1 - c0)
    assert abs(column(x1) - target) < 1e-3
    return np.array([x1, (sim.image_size[1] / 2 - K[1, 2]) / K[1, 1] * z, z])


@pytest.fixture(scope="module")
def captured(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[dict[str, Any]]]:
    """(folder with points.csv, bg_left.png, bg_right.png and the pairs; truth of every row)."""
    folder = tmp_path_factory.mktemp("curve_sim")
    sim = SimRig(medium="water", target="spot", image_scale=0.5, seed=5)

    def save(name: str) -> None:
        for side, image in zip(("left", "right"), sim.render(), strict=True):
            assert cv2.imwrite(str(folder / f"{name}_{side}.png"), image)

    save("bg")
    truths = []
    for k in range(INSIDE_PAIRS + len(EDGE)):
        if k < INSIDE_PAIRS:
            sim.next_view()
        else:
            sim.show_spot(place_at_column(sim, *EDGE[k - INSIDE_PAIRS]))
        save(f"{k:02d}")
        truths.append(sim.view_truth()["spot"])
    rows = [f"{k:02d}_left.png,{k:02d}_right.png,{t['distance_m']!r}" for k, t in enumerate(truths)]
    (folder / "points.csv").write_text("left,right,distance_m\n" + "\n".join(rows) + "\n")
    return folder, truths


@pytest.mark.slow
def test_curve_on_the_simulated_rig_in_water(
    captured: tuple[Path, list[dict[str, Any]]], tmp_path: Path
) -> None:
    folder, truths = captured
    out = tmp_path / "curve.json"
    result = subprocess.run(
        [
            str(VERGECAL),
            "calibrate",
            "curve",
            "--manifest",
            str(folder / "points.csv"),
            "--background-left",
            str(folder / "bg_left.png"),
            "--background-right",
            str(folder / "bg_right.png"),
            "--out",
            str(out),
            "--json",
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert json.loads(out.read_text()) == data
    assert min(t["distance_m"] for t in truths[:INSIDE_PAIRS]) < 1.2
    assert max(t["distance_m"] for t in truths[:INSIDE_PAIRS]) > 3.0
    points = data["points"]
    inside = points[:INSIDE_PAIRS]
    edge = points[INSIDE_PAIRS:]
    assert all(not p["outside"] and p["used"] for p in inside)
    assert all(p["outside"] and not p["used"] for p in edge)
    assert [p["outside_reasons"] for p in edge] == [
        [f"cut off by the {side} image border"] for _, side, _ in EDGE
    ]
    warnings = result.stderr.strip().splitlines()
    assert len(warnings) == len(EDGE)
    for line, p in zip(warnings, edge, strict=True):
        assert line.startswith(f"vergecal: warning: {p['label']}") and "left out" in line
    # measured (seed 5): RMSE 0.91 %, max 1.59 % inside; b = -1.036 (a pinhole pair: -1; the
    # port's refraction and the lens distortion of the raw images bend it); outside RMS 5.4 %
    assert data["rmse_percent"] < 1.5
    assert data["max_error_percent"] < 2.5
    assert -1.1 < data["b"] < -0.97
    assert data["outside_rmse_percent"] > 2 * data["rmse_percent"]
    # the centroid disparity agrees with the truth's projected ball centres within 1 % (a ball's
    # image centre is not its centre's projection: measured +2.6 px of 396 at 0.8 m)
    for p, t in zip(inside, truths[:INSIDE_PAIRS], strict=True):
        true_disparity = t["pixel_left"][0] - t["pixel_right"][0]
        assert p["disparity_px"] == pytest.approx(true_disparity, rel=0.01)
