"""The rig description: defaults, derived intrinsics, validation with one clear message."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hw.sim.rig import RigDescription, RigError, load_rig, rig_from_dict


def test_defaults_are_the_tank_rig() -> None:
    rig = load_rig(None)
    assert rig == RigDescription()
    K = rig.K("left")
    assert K[0, 0] == pytest.approx(6.094 / 3.75e-3)
    assert K[0, 0] == K[1, 1]
    assert (K[0, 2], K[1, 2]) == (646.0, 482.0)
    assert rig.K("right")[0, 0] == pytest.approx(6.167 / 3.75e-3)
    np.testing.assert_array_equal(rig.dist("right"), [-0.12, 0.05, 0, 0, 0])


def test_to_dict_is_complete_and_round_trips(tmp_path: Path) -> None:
    rig = rig_from_dict({"baseline_m": 0.11, "principal_offset_px": [[3, -2], [0, 1.5]]})
    data = rig.to_dict()
    assert set(data) == {f for f in RigDescription.__dataclass_fields__}
    assert data["mount_tilt_deg"] == {"pitch": 0.1, "roll": 0.1}
    assert data["port"] == {"distance_m": 0.03, "thickness_m": 0.008, "n_glass": 1.49}
    path = tmp_path / "rig.json"
    path.write_text(json.dumps(data))
    assert load_rig(path) == rig
    assert rig.K("left")[0, 2] == 649.0 and rig.K("right")[1, 2] == 483.5


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"baseline": 0.29}, "unknown field 'baseline'"),
        ({"baseline_m": "wide"}, "'baseline_m' must be a finite number"),
        ({"baseline_m": -0.1}, "'baseline_m' must be > 0"),
        ({"focal_mm": [6.0]}, "'focal_mm' must be a 2 list"),
        ({"distortion": [[0, 0, 0, 0], [0, 0, 0, 0, 0]]}, "'distortion' must be a 2x5 list"),
        ({"image_size": [1292.5, 964]}, "'image_size' must be [w, h]"),
        ({"port": {"distance_m": 0.03, "n": 1.5}}, "'port' has unknown key 'n'"),
        ({"port": {"n_glass": 0.5}}, "'port.n_glass' must be a refractive index"),
        ({"mount_tilt_deg": 0.1}, "'mount_tilt_deg' must be an object"),
        ({"n_water": True}, "'n_water' must be a finite number"),
        ({"seed": -1}, "'seed' must be a non-negative integer"),
        ({"principal_offset_px": [[700, 0], [0, 0]]}, "'principal_offset_px' puts the left"),
        ([1, 2], "must be a JSON object"),
        (
            {"distortion": [[-0.12, 0.05, 0, 0, 0], [-1.5, 0, 0, 0, 0]]},
            "'distortion' of the right camera [-1.5, 0.0, 0.0, 0.0, 0.0] does not invert",
        ),
    ],
)
def test_invalid_fields_name_the_field(data: object, message: str) -> None:
    with pytest.raises(RigError) as info:
        rig_from_dict(data)
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_distortion_is_accepted_up_to_the_fold_at_the_image_corners() -> None:
    """Barrel k1 folds over at r^2 = 1 / (3 |k1|), r_d = 2 r / 3: the default image corner
    (r_d = 0.496) still inverts at k1 = -0.59 and no longer at -0.61."""
    for k1, ok in ((-0.59, True), (-0.61, False)):
        data = {"distortion": [[k1, 0, 0, 0, 0], [-0.12, 0.05, 0, 0, 0]]}
        if ok:
            rig_from_dict(data)
        else:
            with pytest.raises(RigError, match="'distortion' of the left camera"):
                rig_from_dict(data)


def test_unreadable_files_are_rig_errors(tmp_path: Path) -> None:
    with pytest.raises(RigError, match="cannot read rig description"):
        load_rig(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"baseline_m": 0.29,')
    with pytest.raises(RigError, match="not valid JSON"):
        load_rig(bad)
