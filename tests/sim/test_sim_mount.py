"""The verging mount: step sign convention, slop bounds, tilt, and the pivot-offset baseline."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from hw.sim.geometry import rot_y, rot_ypr
from hw.sim.mount import VergeMount
from hw.sim.rig import MountTilt, RigDescription


def _mount(**fields: object) -> VergeMount:
    rig = replace(RigDescription(), **fields)  # type: ignore[arg-type]
    return VergeMount(rig, rng=np.random.default_rng(7))


def _axis(mount: VergeMount, side: str) -> np.ndarray:
    return mount.pose(side).R_mount_cam @ np.array([0.0, 0.0, 1.0])


def test_each_step_turns_by_deg_per_step_within_the_slop() -> None:
    rig = RigDescription()
    mount = VergeMount(rig, rng=np.random.default_rng(3))
    slop = rig.verge_slop_deg
    for n in range(-6, 7):
        mount.set_steps(n, n)
        yaw_left = np.degrees(mount.pose("left").pivot_yaw_rad)
        yaw_right = np.degrees(mount.pose("right").pivot_yaw_rad)
        assert abs(yaw_left - (-n * rig.deg_per_step)) <= slop
        assert abs(yaw_right - (n * rig.deg_per_step)) <= slop
    # one step between two positions: deg_per_step within twice the slop (two loose draws)
    mount.set_steps(-2, -2)
    before = [np.degrees(mount.pose(s).pivot_yaw_rad) for s in ("left", "right")]
    mount.verge(-1)
    after = [np.degrees(mount.pose(s).pivot_yaw_rad) for s in ("left", "right")]
    assert after[0] - before[0] == pytest.approx(rig.deg_per_step, abs=2 * slop)
    assert after[1] - before[1] == pytest.approx(-rig.deg_per_step, abs=2 * slop)
    assert mount.steps == (-3, -3)


def test_negative_steps_converge_positive_diverge() -> None:
    mount = _mount(verge_slop_deg=0.0, mount_tilt_deg=MountTilt(0.0, 0.0))
    mount.verge(-2)
    assert _axis(mount, "left")[0] > 0.1 and _axis(mount, "right")[0] < -0.1  # toward each other
    mount.set_steps(2, 2)
    assert _axis(mount, "left")[0] < -0.1 and _axis(mount, "right")[0] > 0.1
    mount.set_steps(1, 0)  # positive is outward per camera
    assert _axis(mount, "left")[0] < 0 and abs(_axis(mount, "right")[0]) < 1e-12


def test_slop_is_drawn_per_move_and_kept_until_the_next() -> None:
    mount = _mount(verge_slop_deg=1.0)
    mount.set_steps(-1, -1)
    left, right = mount.pose("left").pivot_yaw_rad, mount.pose("right").pivot_yaw_rad
    mount.set_steps(-1, -2)
    assert mount.pose("left").pivot_yaw_rad == left and mount.pose("right").pivot_yaw_rad != right
    mount.set_steps(-1, -1)  # back to the old position: a new loose angle
    assert mount.pose("right").pivot_yaw_rad != right


def test_tilt_is_fixed_by_the_rig_seed_and_bounded() -> None:
    tilt = MountTilt(pitch=0.5, roll=0.2)
    one, two = _mount(mount_tilt_deg=tilt, seed=4), _mount(mount_tilt_deg=tilt, seed=4)
    other = _mount(mount_tilt_deg=tilt, seed=5)
    for side in ("left", "right"):
        pose = one.pose(side)
        assert abs(np.degrees(pose.tilt_pitch_rad)) <= 0.5
        assert abs(np.degrees(pose.tilt_roll_rad)) <= 0.2
        assert pose.tilt_pitch_rad == two.pose(side).tilt_pitch_rad
    assert one.pose("left").tilt_pitch_rad != other.pose("left").tilt_pitch_rad


@pytest.mark.parametrize("n", [-4, -2, 0, 3])
def test_baseline_follows_the_pivot_offset(n: int) -> None:
    """|C_R - C_L| against the closed form of two centres swinging about their pivots."""
    b, oz = 0.29, 0.02
    mount = _mount(pivot_offset_m=(0.0, 0.0, oz), baseline_m=b)
    mount.verge(n)
    left, right = mount.pose("left"), mount.pose("right")
    th_l, th_r = left.pivot_yaw_rad, right.pivot_yaw_rad
    closed = np.hypot(b + oz * (np.sin(th_r) - np.sin(th_l)), oz * (np.cos(th_r) - np.cos(th_l)))
    assert np.linalg.norm(right.t_mount_cam - left.t_mount_cam) == pytest.approx(closed, abs=1e-12)
    _, T_right_left = mount.extrinsics()
    assert np.linalg.norm(T_right_left) == pytest.approx(closed, abs=1e-12)
    # converging with a forward offset shortens the baseline: 2 oz sin(theta) at 22.5 degrees
    if n == -4:
        assert closed == pytest.approx(b - 2 * oz * np.sin(np.radians(22.5)), abs=2e-4)


def test_general_offset_and_extrinsics_convention() -> None:
    offset = np.array([0.01, -0.005, 0.03])
    mount = _mount(pivot_offset_m=tuple(offset))
    assert np.allclose(
        mount.pose("left").t_mount_cam, rot_y(mount.pose("left").pivot_yaw_rad) @ offset - offset
    )
    mount.set_steps(-3, -2)
    R, T = mount.extrinsics()
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    X_mount = np.array([[0.2, 0.1, 1.5], [-0.4, 0.3, 2.5]])
    poses = {s: mount.pose(s) for s in ("left", "right")}
    X = {s: (X_mount - p.t_mount_cam) @ p.R_mount_cam for s, p in poses.items()}
    np.testing.assert_allclose(X["left"] @ R.T + T, X["right"], atol=1e-12)


def test_each_camera_turns_rigidly_about_its_vertical_pivot_axis() -> None:
    """With tilt and a pivot offset, moving a camera maps every point fixed to it by one rotation
    about the mount's y axis through its pivot: orientation and optical centre agree."""
    offset = np.array([0.01, -0.005, 0.03])
    mount = _mount(pivot_offset_m=tuple(offset), mount_tilt_deg=MountTilt(pitch=3.0, roll=3.0))
    body = np.array([[0.0, 0.0, 0.0], [0.1, -0.2, 0.3], [-0.05, 0.04, 1.0]])  # camera frame
    pivots = {"left": -offset, "right": -offset + np.array([0.29, 0.0, 0.0])}
    before = {s: mount.pose(s) for s in ("left", "right")}
    mount.set_steps(-3, 2)
    for side in ("left", "right"):
        a, b = before[side], mount.pose(side)
        assert abs(np.degrees(a.tilt_roll_rad)) > 0.5  # the tilt is not negligible here
        turn = rot_y(b.pivot_yaw_rad - a.pivot_yaw_rad)
        X_before = body @ a.R_mount_cam.T + a.t_mount_cam
        X_after = body @ b.R_mount_cam.T + b.t_mount_cam
        expected = (X_before - pivots[side]) @ turn.T + pivots[side]
        np.testing.assert_allclose(X_after, expected, atol=1e-12)


def test_reported_angles_follow_the_architecture_order() -> None:
    """``yaw/pitch/roll_rad`` rebuild ``R_mount_cam`` as ``Rz(roll) @ Ry(yaw) @ Rx(pitch)``; the
    mount's own parameters rebuild it as ``Ry(pivot_yaw) @ Rz(tilt_roll) @ Rx(tilt_pitch)``."""
    mount = _mount(mount_tilt_deg=MountTilt(pitch=2.0, roll=2.0))
    mount.set_steps(-4, 3)
    for side in ("left", "right"):
        pose = mount.pose(side)
        rebuilt = rot_ypr(yaw=pose.yaw_rad, pitch=pose.pitch_rad, roll=pose.roll_rad)
        np.testing.assert_allclose(rebuilt, pose.R_mount_cam, atol=1e-12)
        tilt = rot_ypr(yaw=0.0, pitch=pose.tilt_pitch_rad, roll=pose.tilt_roll_rad)
        np.testing.assert_allclose(rot_y(pose.pivot_yaw_rad) @ tilt, pose.R_mount_cam, atol=1e-12)
        assert pose.yaw_rad == pytest.approx(pose.pivot_yaw_rad, abs=np.radians(0.1))
