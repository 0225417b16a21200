"""``sim://`` over the real simulated rig (``hw.sim.SimRig``), at a small image scale."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hw.cameras import SourceError, open_source
from hw.cameras.folder import FolderSource
from hw.cameras.sim import SimSource
from hw.sim import SimRig

FAST = "sim://?target=chessboard&scale=0.1&seed=3"


def test_pairs_are_rendered_bgr_images_with_the_rig_position() -> None:
    with open_source(FAST) as source:
        assert isinstance(source, SimSource)
        w, h = source.image_size
        assert (w, h) == source.rig.image_size
        pairs = [source.read() for _ in range(2)]
    for seq, pair in enumerate(pairs):
        assert pair.seq == seq
        assert pair.left.shape == (h, w, 3) and pair.left.dtype == np.uint8
        assert pair.right.shape == (h, w, 3)
        assert pair.verge_steps == (0, 0)
        assert pair.skew_s == 0.0
    assert pairs[1].t_left >= pairs[0].t_left
    assert pairs[0].left.std() > 10  # a board in front of a wall, not a blank image


def test_steps_callback_moves_the_rig_before_each_render() -> None:
    positions = iter([(0, 0), (-2, -2), (-2, -2), (1, -3)])
    with open_source(FAST, steps=lambda: next(positions)) as source:
        pairs = [source.read() for _ in range(4)]
        assert isinstance(source, SimSource) and source.rig.steps == (1, -3)
    assert [p.verge_steps for p in pairs] == [(0, 0), (-2, -2), (-2, -2), (1, -3)]
    # Verging changes what the cameras see.
    assert np.abs(pairs[0].left.astype(int) - pairs[1].left.astype(int)).mean() > 5


def test_a_failing_steps_callback_is_a_source_error() -> None:
    def broken() -> tuple[int, int]:
        raise RuntimeError("stepper link down")

    with open_source(FAST, steps=broken) as source, pytest.raises(SourceError, match="link down"):
        source.read()


def test_start_position_and_view_changes() -> None:
    with open_source(f"{FAST}&verge_steps=-1,-2&view_every=2") as source:
        assert isinstance(source, SimSource)
        poses = []
        for _ in range(4):
            pair = source.read()
            assert pair.verge_steps == (-1, -2)
            poses.append(source.rig.truth()["T_left_board"])
    assert poses[0] == poses[1] and poses[2] == poses[3] and poses[1] != poses[2]


def test_rig_file_and_simulated_trigger_skew(tmp_path: Path) -> None:
    rig = tmp_path / "rig.json"
    rig.write_text(json.dumps({"sync_skew_ms": 65, "baseline_m": 0.11}))
    with open_source(f"{FAST}&rig={rig}") as source:
        pair = source.read()
    assert pair.skew_s == pytest.approx(0.065)


def test_bad_rig_files_are_source_errors(tmp_path: Path) -> None:
    with pytest.raises(SourceError, match="cannot set up the simulated rig"):
        open_source(f"{FAST}&rig={tmp_path}/missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"baseline_m": "wide"}')
    with pytest.raises(SourceError, match="baseline_m"):
        open_source(f"{FAST}&rig={bad}")


def test_an_existing_rig_can_be_shared() -> None:
    rig = SimRig(None, target="chessboard", image_scale=0.1, seed=1)
    with open_source("sim://?fps=0", sim_rig=rig) as source:
        assert isinstance(source, SimSource) and source.rig is rig
        source.read()
    with pytest.raises(ValueError, match="conflict with sim_rig"):
        open_source("sim://?target=scene", sim_rig=rig)


def test_a_sim_capture_folder_replays_with_its_verge_steps(tmp_path: Path) -> None:
    from hw.sim import capture

    truth = capture(
        tmp_path, pairs=2, verge_steps=-2, image_scale=0.1, supersample=1, target="chessboard"
    )
    with open_source(f"file://{tmp_path}") as source:
        assert isinstance(source, FolderSource)
        assert source.names == [view["name"] for view in truth["views"]]
        pairs = list(source)
    assert [p.verge_steps for p in pairs] == [(-2, -2), (-2, -2)]
