"""``capture(target="pipes")`` writes per-view pipe masks that match the pipes of the truth."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from hw.sim import capture
from hw.sim.camera import PinholeCamera
from hw.sim.port import air_ray_of
from hw.sim.rig import FlatPort

AXIS_SAMPLES = 200
CAP_MARGIN_M = 0.05  # axis samples this close to a pipe's end are left out (its cap is label 0)


@pytest.fixture(scope="module", params=["water", "air"])
def pipes(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp(f"pipes_{request.param}")
    pairs = 2 if request.param == "water" else 1
    capture(folder, target="pipes", pairs=pairs, medium=request.param, image_scale=0.5, seed=4)
    return folder


def _project_left(truth: dict[str, Any], points_left: np.ndarray) -> np.ndarray:
    """(N, 2) true left-image pixels of (N, 3) left-camera points (through the port in water)."""
    camera = PinholeCamera(
        K=np.array(truth["left"]["K"]),
        dist=np.array(truth["left"]["dist"]),
        image_size=tuple(truth["left"]["image_size"]),
    )
    if truth["medium"] == "water":
        rig = truth["rig"]
        port = FlatPort(**rig["port"])
        return camera.distort(air_ray_of(points_left, port, n_water=rig["n_water"]))
    return camera.project(points_left)


def _axis_pixels(
    truth: dict[str, Any], pipe: dict[str, Any], *, margin_m: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Projected axis samples of a pipe (``margin_m`` left out at each end), their depths (m)."""
    half = pipe["length_m"] / 2 - margin_m
    t = np.linspace(-half, half, AXIS_SAMPLES)
    points = np.array(pipe["axis_point_m"]) + t[:, None] * np.array(pipe["axis_direction"])
    return _project_left(truth, points), points[:, 2]


@pytest.mark.slow
def test_masks_label_each_pipe_along_its_projected_axis(pipes: Path) -> None:
    truth = json.loads((pipes / "truth.json").read_text())
    w, h = truth["left"]["image_size"]
    n = truth["rig"]["n_water"] if truth["medium"] == "water" else 1.0
    focal = truth["left"]["K"][0][0] * n
    for view in truth["views"]:
        assert view["mask"] == f"masks/{view['name']}.png"
        mask = cv2.imread(str(pipes / view["mask"]), cv2.IMREAD_UNCHANGED)
        assert mask is not None and mask.dtype == np.uint8 and mask.shape == (h, w)
        pipes_of_view = [obj for obj in view["objects"] if obj["kind"] == "pipe"]
        assert view["mask_labels"] == {str(k): f"pipe_{k}" for k in range(1, 5)}
        assert set(np.unique(mask)) <= set(range(5))
        checked = 0
        for k, pipe in enumerate(pipes_of_view, start=1):
            assert pipe["name"] == f"pipe_{k}"
            pixels, _ = _axis_pixels(truth, pipe, margin_m=CAP_MARGIN_M)
            inside = np.all((pixels >= 2) & (pixels <= [w - 3, h - 3]), axis=1)
            if np.count_nonzero(inside) > AXIS_SAMPLES // 4:  # else the axis is mostly out of view
                u, v = np.rint(pixels[inside]).astype(int).T
                labels = mask[v, u]
                # the axis lies inside the pipe's silhouette: labelled k unless a nearer pipe
                # hides it, or, at either end, the cap (label 0) of a pipe pointing at the camera
                seen = np.flatnonzero(labels > 0)
                assert len(seen) > 0.8 * len(labels), (view["name"], k)
                middle = labels[seen[0] : seen[-1] + 1]
                nearer = (middle > 0) & (middle < k)
                assert np.mean((middle == k) | nearer) >= 0.98, (view["name"], k)
                checked += 1
            # and every pixel labelled k lies within the projected radius of the axis (locally:
            # n f r / z, with 30% for the lens and port distortion and 1.5 px for the pixel)
            pixels, depth = _axis_pixels(truth, pipe)
            ys, xs = np.nonzero(mask == k)
            label_px = np.stack([xs, ys], axis=1).astype(np.float64)
            excess = np.full(len(label_px), np.inf)
            for i in range(AXIS_SAMPLES - 1):
                allowed = 1.3 * focal * pipe["radius_m"] / depth[i] + 1.5
                gap = _segment_distance(label_px, pixels[i], pixels[i + 1])
                excess = np.minimum(excess, gap - allowed)
            assert excess.max(initial=-1.0) < 0, (view["name"], k, excess.max())
        assert checked >= 3, view["name"]


def _segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) distances of (N, 2) points to the segment a-b."""
    ab = b - a
    t = np.clip(((points - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


def test_other_targets_write_no_masks(tmp_path: Path) -> None:
    for target in ("chessboard", "scene"):
        folder = tmp_path / target
        truth = capture(folder, target=target, pairs=1, image_scale=0.25, supersample=1)
        assert not (folder / "masks").exists()
        assert all("mask" not in view for view in truth["views"])
