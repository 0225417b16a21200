"""A calibration for another image size than the cameras give is flagged, in the live status and
in ``/api/live/measure`` (the new-user trial of issue 5: OpenCV's 640x480 calibration scaled to
646x482 simulated frames with no word but "calibration for no recorded position")."""

from __future__ import annotations

import copy
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from backend.live.calibration import LiveCalibration, size_warning, with_frame_size
from backend.stereo.calib_file import stereo_model_from_dict
from calib_store.db import open_store
from hw.sim import SimRig
from hw.sim.geometry import apply, invert
from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, role_headers
from tests.backend.live.helpers import water_doc_from_truth
from tests.backend.live.test_live_service import save_active
from tests.backend.service_helpers import app_settings, running_app

PATIENCE_S = 120.0
"""How long the pipeline may take to process a pair on a loaded machine (not a speed check)."""


def _as_if_for(doc: dict[str, Any], size: tuple[int, int]) -> dict[str, Any]:
    """The document as a calibration of ``size`` images: K scaled the way the pipeline scales
    it back (so the numbers still fit the frames, only the size says another camera)."""
    out = copy.deepcopy(doc)
    w, h = doc["image_size"]
    sx, sy = size[0] / w, size[1] / h
    for side in ("left", "right"):
        K = np.array(out[side]["K"])
        K[0, 0] *= sx
        K[1, 1] *= sy
        K[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
        K[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
        out[side]["K"] = K.tolist()
    out["image_size"] = list(size)
    return out


def _calibration(size: tuple[int, int]) -> LiveCalibration:
    doc = water_doc_from_truth(SimRig(medium="water", target="scene", image_scale=0.25).truth())
    model = stereo_model_from_dict(_as_if_for(doc, size))
    return LiveCalibration(model, (3,), "exact", 0, "v3")


def test_a_clean_scale_is_quiet_and_another_size_is_named() -> None:
    assert size_warning(_calibration((1292, 964)), (646, 482)) is None  # half size
    assert size_warning(_calibration((1292, 964)), (323, 241)) is None  # a quarter, rounded
    assert size_warning(_calibration((646, 482)), (646, 482)) is None
    assert size_warning(_calibration((640, 480)), (646, 482)) == (
        "calibration v3 is for 640x480 images, the cameras give 646x482: scaled; ranges are "
        "doubtful"
    )
    assert size_warning(_calibration((640, 480)), (646, 400)) == (
        "calibration v3 is for 640x480 images, the cameras give 646x400: another aspect ratio, "
        "not usable"
    )
    assert size_warning(LiveCalibration(None, (), "none", None, "none"), (646, 482)) is None
    flagged = with_frame_size(_calibration((640, 480)), (646, 482))
    assert flagged.warnings[-1].startswith("calibration v3 is for 640x480")
    assert with_frame_size(flagged, (646, 482)) == flagged  # once, however many frames
    assert flagged.as_dict()["warnings"] == list(flagged.warnings)


@pytest.mark.slow
def test_the_live_status_and_measure_say_the_size_differs(tmp_path: Path) -> None:
    settings = app_settings(
        tmp_path,
        admin_password=ADMIN_PASSWORD,
        cameras="sim://?target=scene&medium=water&scale=0.5&fps=5",
    )
    rig = SimRig(medium="water", target="scene", image_scale=0.5)
    truth = rig.truth()
    store = open_store(settings.data_dir)
    try:
        version = save_active(store, _as_if_for(water_doc_from_truth(truth), (640, 480)), 0)
    finally:
        store.close()
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=60) as client:
        headers = role_headers(client)["support"]
        deadline = time.monotonic() + PATIENCE_S
        while True:
            status = client.get("/api/live/status", headers=headers).json()
            last = status.get("last")
            if last is not None and last["calibration"]["version_ids"] == [version]:
                break
            assert time.monotonic() < deadline, status
            time.sleep(0.1)
        expected = (
            f"calibration v{version} is for 640x480 images, the cameras give 646x482: scaled; "
            "ranges are doubtful"
        )
        assert expected in last["calibration"]["warnings"], last
        assert expected in last["warnings"]

        obj = truth["objects"][0]
        point = apply(invert(rig.T_cam_mount("left")), np.array(obj["position_m"])[None])
        ((x, y),) = rig.project("left", point)
        measured = client.get("/api/live/measure", params={"x": x, "y": y}, headers=headers)
        assert measured.status_code == 200, measured.text
        assert expected in measured.json()["calibration"]["warnings"]
