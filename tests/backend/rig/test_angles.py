"""Commanded and estimated angles: the signs against the simulated mount's true extrinsics."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from backend.rig.angles import commanded_convergence_deg, convergence_deg, rig_angles
from hw.sim.mount import VergeMount
from hw.sim.rig import RigDescription


def test_verge_minus_two_commands_22_5_degrees_of_convergence() -> None:
    assert commanded_convergence_deg((-2, -2), 5.625) == pytest.approx(22.5)
    assert commanded_convergence_deg((3, 3), 5.625) == pytest.approx(-33.75)
    assert commanded_convergence_deg((-1, 0), 2.0) == pytest.approx(2.0)


@pytest.mark.parametrize("steps", [(-2, -2), (0, 0), (1, 1), (-3, 1)])
def test_commanded_convergence_is_the_yaw_of_the_true_r_right_left(steps: tuple[int, int]) -> None:
    # A mount without slop or tilt: the true R_right_left is the commanded one exactly.
    rig = dataclasses.replace(
        RigDescription(),
        verge_slop_deg=0.0,
        mount_tilt_deg=dataclasses.replace(RigDescription().mount_tilt_deg, pitch=0.0, roll=0.0),
    )
    mount = VergeMount(rig, rng=np.random.default_rng(0))
    mount.set_steps(*steps)
    R_right_left, _ = mount.extrinsics()
    assert convergence_deg(R_right_left) == pytest.approx(
        commanded_convergence_deg(steps, rig.deg_per_step), abs=1e-9
    )


def test_the_loose_mount_makes_the_estimate_differ_from_the_command() -> None:
    mount = VergeMount(RigDescription(verge_slop_deg=0.3), rng=np.random.default_rng(3))
    mount.verge(-2)
    R_right_left, _ = mount.extrinsics()
    angles = rig_angles(
        mount.steps, mount.steps, deg_per_step=5.625, R_right_left=R_right_left, estimate_source="x"
    )
    assert angles.commanded_convergence_deg == pytest.approx(22.5)
    assert angles.estimated_convergence_deg is not None
    assert 0.0 < abs(angles.estimated_convergence_deg - 22.5) <= 0.6 + 1e-6  # two slops of 0.3
    assert angles.commanded_deg == (-11.25, -11.25)
    assert angles.as_dict()["estimate_source"] == "x"


def test_no_calibration_no_estimate() -> None:
    angles = rig_angles((1, 2), (3, 4), deg_per_step=1.8, estimate_source="none (none)")
    assert angles.estimated_convergence_deg is None and angles.estimate_source is None
    assert angles.target_deg == pytest.approx((5.4, 7.2))
