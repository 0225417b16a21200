"""``hw.sim.capture``: the pairs folder and a complete, consistent, deterministic truth.json."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from hw.sim import SimError, SimRig, capture
from hw.sim.geometry import apply, invert, rigid, rot_ypr

FAST = {"image_scale": 0.25, "supersample": 1}


def _pose(truth: dict, side: str) -> np.ndarray:
    return rigid(np.array(truth[side][f"R_mount_{side}"]), np.array(truth[side][f"t_mount_{side}"]))


def test_chessboard_truth_is_complete_and_consistent(tmp_path: Path) -> None:
    truth = capture(tmp_path, target="chessboard", pairs=3, verge_steps=-2, seed=5, **FAST)
    on_disk = json.loads((tmp_path / "truth.json").read_text())
    assert on_disk == json.loads(json.dumps(truth))
    assert on_disk["rig"]["baseline_m"] == 0.29 and set(on_disk["rig"]) >= {"port", "n_water"}
    assert (on_disk["medium"], on_disk["verge_steps"], on_disk["steps"]) == ("air", -2, [-2, -2])
    assert on_disk["board"] == {"cols": 9, "rows": 6, "square_m": 0.034}
    w, h = on_disk["left"]["image_size"]
    assert (w, h) == (323, 241)
    R, T = np.array(on_disk["R"]), np.array(on_disk["T"])
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    T_right_left = invert(_pose(on_disk, "right")) @ _pose(on_disk, "left")
    np.testing.assert_allclose(T_right_left[:3, :3], R, atol=1e-12)
    np.testing.assert_allclose(T_right_left[:3, 3], T, atol=1e-12)
    assert on_disk["baseline_m"] == pytest.approx(np.linalg.norm(T))
    assert [v["name"] for v in on_disk["views"]] == ["0001", "0002", "0003"]
    board = on_disk["board"]
    i, j = np.meshgrid(np.arange(board["cols"]), np.arange(board["rows"]))
    corners = np.stack([i.ravel(), j.ravel(), 0 * i.ravel()], axis=1) * board["square_m"]
    for view in on_disk["views"]:
        for side in ("left", "right"):
            image = cv2.imread(str(tmp_path / view[side]))
            assert image is not None and image.shape == (h, w, 3)
        T_left_board = rigid(np.array(view["R_left_board"]), np.array(view["T_left_board"]))
        R_lb = T_left_board[:3, :3]
        np.testing.assert_allclose(R_lb @ R_lb.T, np.eye(3), atol=1e-12)
        for side, T_side_left in (("left", np.eye(4)), ("right", T_right_left)):
            K, dist = np.array(on_disk[side]["K"]), np.array(on_disk[side]["dist"])
            points = apply(T_side_left @ T_left_board, corners)
            pixels, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), K, dist)
            pixels = pixels.reshape(-1, 2)
            assert (pixels >= 0).all() and (pixels[:, 0] < w).all() and (pixels[:, 1] < h).all()
    poses = [tuple(map(tuple, v["R_left_board"])) for v in on_disk["views"]]
    assert len(set(poses)) == 3


def test_same_seed_same_files_other_seed_other_files(tmp_path: Path) -> None:
    def run(name: str, seed: int) -> tuple[dict, bytes]:
        truth = capture(
            tmp_path / name, target="chessboard", medium="water", pairs=2, seed=seed, **FAST
        )
        return truth, (tmp_path / name / "right" / "0002.png").read_bytes()

    first, again, other = run("a", 3), run("b", 3), run("c", 4)
    assert first == again
    assert first[0] != other[0] and first[1] != other[1]


@pytest.mark.parametrize("target", ["scene", "pipes"])
def test_object_targets_carry_object_truth(tmp_path: Path, target: str) -> None:
    truth = capture(tmp_path, target=target, pairs=2, medium="water", verge_steps=-1, **FAST)
    for view in truth["views"]:
        objects = view["objects"]
        assert objects and all(
            {"name", "kind", "position_m", "z_m", "range_m"} <= set(o) for o in objects
        )
        for obj in objects:
            p = np.array(obj["position_m"])
            assert obj["z_m"] == pytest.approx(p[2]) and obj["range_m"] == pytest.approx(
                np.linalg.norm(p)
            )
    if target == "scene":
        names = {o["name"]: o for o in truth["views"][0]["objects"]}
        assert set(names) == {"bar_left", "bar_right", "cone", "pvc_pipe", "bar_far"}
        # depths are along the mount z; verged by one step the left frame is turned ~5.6 degrees
        assert names["bar_far"]["range_m"] == pytest.approx(3.125, abs=0.05)
    else:
        pipes = truth["views"][0]["objects"]
        assert all(o["kind"] == "pipe" and 0.05 <= o["radius_m"] <= 0.1 for o in pipes)
        assert all(np.linalg.norm(o["axis_direction"]) == pytest.approx(1.0) for o in pipes)
        assert truth["views"][0]["objects"] != truth["views"][1]["objects"]  # a new layout


def test_scene_objects_are_seen_by_both_cameras_in_water() -> None:
    sim = SimRig(target="scene", medium="water", image_scale=0.25)
    w, h = sim.image_size
    T_mount_left = invert(sim.T_cam_mount("left"))
    for obj in sim.truth()["objects"]:
        point = apply(T_mount_left, np.array([obj["position_m"]]))
        for side in ("left", "right"):
            u, v = sim.project(side, point)[0]
            assert 0 <= u < w and 0 <= v < h, (obj["name"], side)


def test_bad_arguments(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="pairs must be >= 1"):
        capture(tmp_path, pairs=0)
    with pytest.raises(ValueError, match="unknown target"):
        capture(tmp_path, target="moon", **FAST)
    with pytest.raises(SimError, match="seed must be a non-negative integer, got -1"):
        SimRig(target="scene", seed=-1, **FAST)
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(OSError):
        capture(blocker / "out", pairs=1, **FAST)


def test_verged_board_views_or_a_clear_error(tmp_path: Path) -> None:
    """Converged 4 steps in air the cameras still share a board; 6 steps (33.75 deg each) not."""
    truth = capture(tmp_path / "a", target="chessboard", pairs=2, verge_steps=-4, **FAST)
    assert truth["steps"] == [-4, -4] and truth["baseline_m"] < 0.29
    with pytest.raises(SimError, match="visible to both cameras at steps"):
        capture(tmp_path / "b", target="chessboard", pairs=1, verge_steps=-6, **FAST)


def test_simrig_moves_and_reports_its_steps() -> None:
    sim = SimRig(target="scene", image_scale=0.1, seed=2)
    assert (sim.truth()["verge_steps"], sim.truth()["steps"]) == (0, [0, 0])
    sim.verge(-2)
    assert (sim.truth()["verge_steps"], sim.truth()["steps"]) == (-2, [-2, -2])
    sim.set_steps(sim.steps[0], sim.steps[1] + 1)
    truth = sim.truth()
    assert sim.steps == (-2, -1) and truth["steps"] == [-2, -1]
    assert "verge_steps" in truth and truth["verge_steps"] is None  # not a symmetric position
    assert '"verge_steps": null' in json.dumps(truth)
    assert truth["left"]["commanded_yaw_deg"] == pytest.approx(11.25)
    assert truth["right"]["commanded_yaw_deg"] == pytest.approx(-5.625)
    for side in ("left", "right"):
        angles = {k: np.radians(truth[side][f"{k}_deg"]) for k in ("yaw", "pitch", "roll")}
        rebuilt = rot_ypr(**angles)  # ARCHITECTURE order
        np.testing.assert_allclose(rebuilt, truth[side][f"R_mount_{side}"], atol=1e-12)
        slop = abs(truth[side]["pivot_yaw_deg"] - truth[side]["commanded_yaw_deg"])
        assert slop <= truth["rig"]["verge_slop_deg"]
        assert abs(truth[side]["tilt_roll_deg"]) <= truth["rig"]["mount_tilt_deg"]["roll"]
    left, right = sim.render()
    assert left.shape == right.shape == (sim.image_size[1], sim.image_size[0], 3)
    assert left.dtype == np.uint8
