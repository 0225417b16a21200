"""The viewer's parts without the app: camera poses, captions, the scene fed by a real pipeline
on synthetic pairs (a textured plane 2 m away), and the start-up rules (off, busy port)."""

from __future__ import annotations

import itertools
import math
import socket
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import viser

from backend.config import load_settings
from backend.live import LiveCalibration, LivePipeline, LiveSettings
from backend.live.settings import CloudSettings
from backend.stereo.calib_file import stereo_model_from_dict
from backend.viz.captions import scene_label, verge_figures
from backend.viz.poses import camera_poses, rotation, wxyz
from backend.viz.scene import RigScene
from backend.viz.service import ViewerStatus, start_viewer
from hw.cameras import FramePair
from tests.backend.live.helpers import pinhole_doc, shifted_pair
from tests.calib_store.store_docs import rotation as rotation_of

W, H = 320, 240
FX, BASELINE_M, DISPARITY_PX = 400.0, 0.1, 20
PLANE_Z_M = FX * BASELINE_M / DISPARITY_PX
PATIENCE_S = 60.0
"""How long to wait for the pipeline and the scene (a hang guard, not a limit)."""


def until(what: str, condition: Callable[[], bool]) -> None:
    deadline = time.monotonic() + PATIENCE_S
    while not condition():
        assert time.monotonic() < deadline, f"never got there: {what}"
        time.sleep(0.01)


def test_camera_poses_are_the_calibrations_extrinsics() -> None:
    doc = pinhole_doc(W, H, fx=FX, baseline_m=0.29)
    R = rotation_of(yaw=math.radians(-11.0), pitch=0.01, roll=-0.02)
    doc = {**doc, "R": R.tolist(), "T": [-0.29, 0.004, 0.02]}
    model = stereo_model_from_dict(doc)
    left, right = camera_poses(model)
    assert np.array_equal(left.R_rig_camera, np.eye(3)) and np.array_equal(left.centre_m, 0 * R[0])
    # a point in the right camera's frame, to the rig frame and back through X_right = R X + T
    X_right = np.array([0.3, -0.2, 2.5])
    X_rig = right.R_rig_camera @ X_right + right.centre_m
    assert np.allclose(R @ X_rig + doc["T"], X_right, atol=1e-12)
    assert left.fov_rad == pytest.approx(2 * math.atan(H / 2 / FX))
    assert left.aspect == pytest.approx(W / H)
    assert np.abs(rotation(wxyz(R)) - R).max() < 1e-12


def pipeline_on_a_plane(
    steps: tuple[int, int], calibration: list[LiveCalibration | None]
) -> LivePipeline:
    """A pipeline on a camera that films a plane at ``PLANE_Z_M`` (a new pair whenever asked);
    ``calibration[0]`` is the calibration it uses."""
    left, right = shifted_pair(W, H, DISPARITY_PX, seed=1)
    seqs = itertools.count(1)

    def camera() -> FramePair:
        seq = next(seqs)
        return FramePair(seq, 100.0 + seq, 100.0 + seq, left, right, steps)

    def load(s: int | None, _extrapolate: bool) -> LiveCalibration:
        chosen = calibration[0]
        if chosen is None:
            return LiveCalibration(None, (), "none", s, "none", ("no active calibration",))
        return chosen

    settings = LiveSettings(cloud=CloudSettings(worker_process=False, voxel_m=0.0))
    return LivePipeline(camera, load, settings=settings)


def node(server: viser.ViserServer, name: str) -> Any:
    """The scene node ``name`` now (re-drawing a node replaces its handle)."""
    handle = server.scene.get_handle_by_name(name)
    assert handle is not None, f"no scene node {name}"
    return handle


@pytest.fixture
def server() -> Iterator[viser.ViserServer]:
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield server
    server.stop()


def test_the_scene_draws_a_results_cloud_cameras_and_verge(server: viser.ViserServer) -> None:
    model = stereo_model_from_dict(pinhole_doc(W, H, fx=FX, baseline_m=BASELINE_M))
    use: list[LiveCalibration | None] = [LiveCalibration(model, (7,), "exact", -1, "v7")]
    pipeline = pipeline_on_a_plane((-1, -1), use)
    drawn = RigScene(server, deg_per_step=5.625)
    sub = pipeline.subscribe(drawn.show)
    pipeline.start()
    try:
        until("the first result drawn", lambda: drawn.shown >= 1)
        result = pipeline.latest()
        assert result is not None and result.cloud is not None
        cloud = node(server, "/rig/cloud")
        assert cloud.visible
        points = np.asarray(cloud.points, dtype=np.float64)
        assert len(points) == len(result.cloud.points_m) > 1000
        assert np.allclose(points, result.cloud.points_m, rtol=1e-3)  # float16 on the wire
        assert np.median(points[:, 2]) == pytest.approx(PLANE_Z_M, rel=0.02)
        assert np.array_equal(cloud.colors, result.cloud.colours)
        right = node(server, "/rig/right")
        assert right.visible
        assert np.allclose(right.position, [BASELINE_M, 0.0, 0.0], atol=1e-12)
        assert right.image is not None and right.image.shape == (120, 160, 3)
        assert node(server, "/rig/label").text == "B 0.100 m | S -1 | verge 11.2° cmd, 0.0° est"
        # what viser keeps for browsers that connect later stays one message per node and
        # property, however many results are drawn (its broadcast buffer; a private attribute)
        buffered = server._websock_server._broadcast_buffer.message_from_id
        before = len(buffered)
        for _ in range(30):
            drawn.show(result)
        assert len(buffered) <= before + 2
        # the calibration goes away: raw images only, the right camera and the cloud hidden
        use[0] = None
        pipeline.reload()
        uncalibrated = "B ? | S -1 | verge 11.2° cmd"
        until("the uncalibrated label", lambda: node(server, "/rig/label").text == uncalibrated)
        assert drawn.key == "none"
        assert not node(server, "/rig/cloud").visible
        assert not node(server, "/rig/right").visible
        assert node(server, "/rig/left").visible
    finally:
        sub.close()
        pipeline.stop()


def test_captions_of_an_asymmetric_rig() -> None:
    model = stereo_model_from_dict(pinhole_doc(W, H, fx=FX, baseline_m=BASELINE_M))
    pipeline = pipeline_on_a_plane(
        (-1, 0), [LiveCalibration(model, (7,), "other_position", None, "v7")]
    )
    pipeline.start()
    try:
        result = pipeline.wait_result(after=0, timeout=PATIENCE_S)
        assert result is not None
    finally:
        pipeline.stop()
    figures = verge_figures(result, deg_per_step=5.625)
    assert figures.position is None and figures.estimated_deg is None  # not for this position
    assert scene_label(figures) == "B 0.100 m | S ? (L -1, R 0) | verge 5.6° cmd"


def test_the_viewer_is_off_when_asked_or_when_its_port_is_busy(tmp_path: Path) -> None:
    off = start_viewer(load_settings(None, data_dir=tmp_path, viewer=False), None)
    assert off.status() == ViewerStatus(
        False, False, "127.0.0.1", 8080, "off (VERGECAL_VIEWER=false)"
    )
    off.stop()
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        refused = start_viewer(load_settings(None, data_dir=tmp_path, viewer_port=port), None)
        status = refused.status()
        assert status.enabled and not status.running and status.url() is None
        assert status.detail.startswith(f"port {port} on 127.0.0.1 is in use: the 3D viewer is off")
        refused.stop()


def test_the_viewer_without_a_pipeline_says_so(tmp_path: Path) -> None:
    viewer = start_viewer(load_settings(None, data_dir=tmp_path, viewer_port=0), None)
    try:
        status = viewer.status()
        assert status.running and status.port > 0
        assert status.url() == f"http://127.0.0.1:{status.port}/"
        assert viewer.scene is not None and viewer.scene.shown == 0
    finally:
        viewer.stop()
    assert not viewer.status().running and viewer.status().detail == "stopped"


def test_the_url_for_a_browser() -> None:
    assert (
        ViewerStatus(True, True, "0.0.0.0", 8080, "").url("rig.local") == "http://rig.local:8080/"
    )
    assert ViewerStatus(True, True, "::", 8080, "").url(None) == "http://127.0.0.1:8080/"
    assert ViewerStatus(True, True, "::1", 8081, "").url("x") == "http://[::1]:8081/"
    assert ViewerStatus(True, False, "::1", 8081, "").url("x") is None
