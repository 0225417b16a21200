"""The 3D viewer in the running service (real app, real ports, the simulated tank in water):
the viser server answers with its client page, its scene holds the live cloud and both cameras
at the calibration's pose, and follows a new activation and a verge move; a busy port leaves
the viewer off and the service up.

The scene is read with viser's own server-side API (``scene.get_handle_by_name``): what every
browser that connects is sent."""

from __future__ import annotations

import math
import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
import viser

from backend.calibration.verged import VergedModel, predicted_calibration
from backend.main import create_app
from backend.stereo.calib_file import stereo_model_from_dict
from backend.stereo.model import StereoModel
from backend.viz.poses import R_WORLD_RIG, rotation
from calib_store import versions
from calib_store.db import Store, open_store
from hw.sim import SimRig
from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, login
from tests.backend.rig.docs import verged_model_doc
from tests.backend.service_helpers import app_settings, running_app
from tests.backend.stereo.helpers import calibration_from_truth
from tests.backend.viz.client_bundle import unpack_page, url_hosts

PATIENCE_S = 60.0
"""How long to wait for the scene to get somewhere (a hang guard, not a limit)."""

DOCUMENTATION_HOSTS = {
    "docs.pmnd.rs",
    "fb.me",
    "github.com",
    "jcgt.org",
    "mantine.dev",
    "opencollective.com",
    "react.dev",
    "viser.studio",
    "www.w3.org",
}
"""Hosts named in the client's code only in error messages, licences, links and XML name spaces."""
DRACO_HOST = "www.gstatic.com"
"""The one host the client could fetch from: three.js's Draco decoder, only for Draco-compressed
GLB meshes, which vergecal never sends."""


def save_active(store: Store, kind: str, doc: dict[str, Any], verge_steps: Any) -> int:
    with store.transaction() as session:
        version = versions.save_version(
            session, "default", kind, "water", doc, created_by="lab", verge_steps=verge_steps
        )
        versions.activate(session, version, by="lab", approve=True)
        return version.id


def wait_for(what: str, done: Callable[[], bool]) -> None:
    deadline = time.monotonic() + PATIENCE_S
    while not done():
        assert time.monotonic() < deadline, f"the scene never got there: {what}"
        time.sleep(0.05)


def node(scene: viser.SceneApi, name: str) -> Any:
    handle = scene.get_handle_by_name(name)
    assert handle is not None, f"no scene node {name}"
    return handle


def assert_frusta_at(scene: viser.SceneApi, model: StereoModel) -> None:
    """The right frustum's pose relative to the left one is the calibration's R, T."""
    left, right = node(scene, "/rig/left"), node(scene, "/rig/right")
    assert left.visible and right.visible
    R_rig_left, p_left = rotation(left.wxyz), np.asarray(left.position)
    R_rig_right, p_right = rotation(right.wxyz), np.asarray(right.position)
    R = R_rig_right.T @ R_rig_left  # X_right = R X_left + T
    T = R_rig_right.T @ (p_left - p_right)
    assert np.abs(R - np.asarray(model.R_right_left)).max() < 1e-9
    assert np.abs(T - np.asarray(model.T_right_left)).max() < 1e-9
    fy = model.left.K_array[1, 1]
    assert left.fov == pytest.approx(2 * math.atan2(model.image_size[1] / 2, fy), abs=1e-12)


def moved(doc: dict[str, Any]) -> dict[str, Any]:
    """``doc`` with the right camera turned by 0.6 degrees and moved 12 mm (a recalibration)."""
    a = math.radians(0.6)
    turn = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
    T = np.add(doc["T"], [0.004, -0.003, 0.011])
    return {**doc, "R": (turn @ np.asarray(doc["R"])).tolist(), "T": T.tolist()}


@pytest.mark.slow
def test_the_viewer_shows_the_live_cloud_and_the_cameras_and_follows_the_rig(
    tmp_path: Path,
) -> None:
    settings = app_settings(tmp_path, admin_password=ADMIN_PASSWORD)
    # the rig's true in-air pinhole calibration: the refractive one builds its cloud more slowly
    doc = calibration_from_truth(SimRig(medium="water", target="scene", image_scale=0.25).truth())
    store = open_store(settings.data_dir)
    app = create_app(settings)
    try:
        first = save_active(store, "stereo", doc, 0)
        with running_app(settings, app=app) as base, httpx.Client(base_url=base) as client:
            health = client.get("/api/health", timeout=30).json()
            url = f"http://127.0.0.1:{settings.viewer_port}/"
            assert health["viewer"]["running"] and health["viewer"]["enabled"]
            assert health["viewer"]["port"] == settings.viewer_port
            assert health["viewer"]["url"] == url
            # the client page is served by the viser server, from the wheel
            page = httpx.get(url, timeout=30)
            assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
            assert '<div id="root">' in page.text
            assert url_hosts(page.text) <= {"www.w3.org"}  # the page itself: an SVG name space
            css, js = unpack_page(page.text)
            assert len(js) > 1_000_000 and url_hosts(css) == set()
            assert url_hosts(js) <= DOCUMENTATION_HOSTS | {DRACO_HOST}

            viewer = app.state.viewer
            scene, drawn = viewer.server.scene, viewer.scene
            wait_for("the cloud of the first version", lambda: drawn.key == f"v{first}")
            wait_for("a result drawn", lambda: drawn.shown >= 1)
            # the rig frame stands upright in viser's z-up world
            assert np.abs(rotation(node(scene, "/rig").wxyz) - R_WORLD_RIG).max() < 1e-12
            cloud = node(scene, "/rig/cloud")
            points, colours = np.asarray(cloud.points), np.asarray(cloud.colors)
            assert cloud.visible and len(points) > 100 and colours.shape == points.shape
            assert len(np.unique(colours, axis=0)) > 10  # coloured by the image, not one colour
            depth = np.median(points[:, 2].astype(float))  # rig frame: z forward, metres
            assert 0.5 < depth < 10.0
            assert_frusta_at(scene, stereo_model_from_dict(doc))
            assert node(scene, "/rig/left").image is not None  # the textures
            label = node(scene, "/rig/label").text
            assert label.startswith(f"B {np.linalg.norm(doc['T']):.3f} m | S 0 | verge 0.0° cmd")

            # lab staff activate a recalibration: the frusta move to it
            second_doc = moved(doc)
            second = save_active(store, "stereo", second_doc, 0)
            app.state.pipeline.reload()  # as the activation route does (else within 2 s)
            wait_for("the frusta of the second version", lambda: drawn.key == f"v{second}")
            assert_frusta_at(scene, stereo_model_from_dict(second_doc))

            # a verged model, and the rig verges one step: the frusta move to its prediction
            model_doc = verged_model_doc([-2, -1, 0])
            verged = save_active(store, "verged_model", model_doc, [-2, -1, 0])
            app.state.pipeline.reload()
            operator = login(client, "admin", ADMIN_PASSWORD)
            response = client.post(
                "/api/rig/verge", json={"steps": -1, "wait_s": 10}, headers=operator, timeout=30
            )
            assert response.status_code == 200, response.text
            wait_for("the verged prediction", lambda: drawn.key == f"v{verged}@S=-1")
            wait_for("the label of S=-1", lambda: "| S -1 |" in node(scene, "/rig/label").text)
            predicted = predicted_calibration(VergedModel.from_dict(model_doc), -1)
            assert_frusta_at(scene, stereo_model_from_dict(predicted))
            assert "11.2° cmd" in node(scene, "/rig/label").text  # -(l + r) * 5.625
            assert "est" in node(scene, "/rig/label").text
        assert app.state.viewer.status().running is False  # stopped with the service
    finally:
        store.close()


def test_a_busy_viewer_port_leaves_the_viewer_off_and_the_service_up(tmp_path: Path) -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        settings = app_settings(tmp_path, viewer_port=port, live=False)
        with running_app(settings) as base:
            response = httpx.get(base + "/api/health", timeout=30)
            assert response.status_code == 200
            body = response.json()
            assert body["status"] == "degraded"
            viewer = body["viewer"]
            assert viewer["enabled"] and not viewer["running"] and viewer["url"] is None
            assert viewer["port"] == port
            assert f"port {port} on 127.0.0.1 is in use" in viewer["detail"]
            assert "VERGECAL_VIEWER_PORT" in viewer["detail"]
