"""The verging mount: step sign convention, slop bounds, tilt, and the pivot-offset baseline."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from hw.sim.geometry import rot_y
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
        yaw_left = np.degrees(mount.pose("left").yaw_rad)
        yaw_right = np.degrees(mount.pose("right").yaw_rad)
        assert abs(yaw_left - (-n * rig.deg_per_step)) <= slop
        assert abs(yaw_right - (n * rig.deg_per_step)) <= slop
    # one step between two positions: deg_per_step within twice the slop (two loose draws)
    mount.set_steps(-2, -2)
    before = [np.degrees(mount.pose(s).yaw_rad) for s in ("left", "right")]
    mount.verge(-1)
    after = [np.degrees(mount.pose(s).yaw_rad) for s in ("left", "right")]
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
    left, right = mount.pose("left").yaw_rad, mount.pose("right").yaw_rad
    mount.set_steps(-1, -2)
    assert mount.pose("left").yaw_rad == left and mount.pose("right").yaw_rad != right
    mount.set_steps(-1, -1)  # back to the old position: a new loose angle
    assert mount.pose("right").yaw_rad != right


def test_tilt_is_fixed_by_the_rig_seed_and_bounded() -> None:
    tilt = MountTilt(pitch=0.5, roll=0.2)
    one, two = _mount(mount_tilt_deg=tilt, seed=4), _mount(mount_tilt_deg=tilt, seed=4)
    other = _mount(mount_tilt_deg=tilt, seed=5)
    for side in ("left", "right"):
        pose = one.pose(side)
        assert abs(np.degrees(pose.pitch_rad)) <= 0.5 and abs(np.degrees(pose.roll_rad)) <= 0.2
        assert pose.pitch_rad == two.pose(side).pitch_rad
    assert one.pose("left").pitch_rad != other.pose("left").pitch_rad


@pytest.mark.parametrize("n", [-4, -2, 0, 3])
def test_baseline_follows_the_pivot_offset(n: int) -> None:
    """|C_R - C_L| against the closed form of two centres swinging about their pivots."""
    b, oz = 0.29, 0.02
    mount = _mount(pivot_offset_m=(0.0, 0.0, oz), baseline_m=b)
    mount.verge(n)
    left, right = mount.pose("left"), mount.pose("right")
    th_l, th_r = left.yaw_rad, right.yaw_rad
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
        mount.pose("left").t_mount_cam, rot_y(mount.pose("left").yaw_rad) @ offset - offset
    )
    mount.set_steps(-3, -2)
    R, T = mount.extrinsics()
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    X_mount = np.array([[0.2, 0.1, 1.5], [-0.4, 0.3, 2.5]])
    poses = {s: mount.pose(s) for s in ("left", "right")}
    X = {s: (X_mount - p.t_mount_cam) @ p.R_mount_cam for s, p in poses.items()}
    np.testing.assert_allclose(X["left"] @ R.T + T, X["right"], atol=1e-12)
