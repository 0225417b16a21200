"""The live stream, settings and measurement routes through the real app on a real port.

The simulated tank in water at quarter size streams at 5 fps; the store holds its true
refractive calibration, so the pipeline rectifies and matches every pair.
"""

from __future__ import annotations

import json
import socket
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import httpx
import numpy as np
import pytest
from websockets.exceptions import InvalidStatus
from websockets.sync.client import ClientConnection, connect

from hw.sim import SimRig
from hw.sim.geometry import apply, invert
from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, role_headers
from tests.backend.live.helpers import water_doc_from_truth
from tests.backend.live.test_live_service import save_active
from tests.backend.service_helpers import app_settings, running_app
from tests.backend.stereo.test_measure_scene import near_surface_range

pytestmark = pytest.mark.slow

PATIENCE_S = 120.0
"""How long to wait for the app to get somewhere (a hang guard, not a limit)."""

RIG = {"medium": "water", "target": "scene", "image_scale": 0.25}
RIG_SIZE = (323, 241)
"""The simulated frames of ``RIG`` (1292x964 at quarter size), pixels."""


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """The running app with the sim's exact calibration active; its URLs and role headers."""
    from calib_store.db import open_store

    settings = app_settings(tmp_path_factory.mktemp("stream"), admin_password=ADMIN_PASSWORD)
    store = open_store(settings.data_dir)
    try:
        save_active(store, water_doc_from_truth(SimRig(**RIG).truth()), 0)
    finally:
        store.close()
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=60) as client:
        roles = role_headers(client)
        token = roles["support"]["Authorization"].removeprefix("Bearer ")
        yield {
            "client": client,
            "roles": roles,
            "ws": base.replace("http://", "ws://") + "/api/ws/live",
            "token": token,
        }


def receive_frame(ws: ClientConnection) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The next frame's header and decoded images (skipping a ``hello``)."""
    while True:
        message = ws.recv(timeout=PATIENCE_S)
        assert isinstance(message, str), "a header comes before its images"
        header: dict[str, Any] = json.loads(message)
        if header["type"] == "frame":
            break
    images = {}
    for expected in header["images"]:
        data = ws.recv(timeout=PATIENCE_S)
        assert isinstance(data, bytes)
        name, _, jpeg = data.partition(b"\n")
        assert name.decode() == expected
        image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
        assert image is not None, f"{expected} is not a JPEG"
        images[expected] = image
    return header, images


def test_frames_arrive_with_their_header_and_images(served: dict[str, Any]) -> None:
    with connect(f"{served['ws']}?token={served['token']}&lines=8", open_timeout=30) as ws:
        hello = json.loads(ws.recv(timeout=PATIENCE_S))
        assert hello["type"] == "hello"
        assert hello["options"] == {
            "images": ["left", "right", "disparity"],
            "quality": 80,
            "max_fps": None,
            "lines": 8,
            "ack": False,
        }
        first, _ = receive_frame(ws)
        header, images = receive_frame(ws)
    assert header["index"] > first["index"] and header["seq"] > first["seq"]
    assert header["images"] == ["left", "right", "disparity"]
    assert header["rectified"] and header["error"] is None
    assert header["calibration"]["how"] == "exact" and header["calibration"]["warnings"] == []
    assert {"rectify", "disparity", "colour"} <= set(header["stage_ms"])
    assert header["skew_ms"] == 0.0 and header["dropped"] >= 0 and header["fps"] >= 0
    assert header["time"] == header["t_left"] and header["sent_at"] >= header["time"]
    assert header["scale"]["colormap"] == "turbo" and header["scale"]["ticks"]
    assert set(header["client"]) == {"sent", "missed", "skipped"}
    assert images["left"].shape == images["disparity"].shape == (241, 323, 3)
    # the epipolar lines: green rows across the rectified images
    b, g, r = (images["left"][:, :, k].astype(float) for k in range(3))
    excess = (g - np.maximum(b, r)).mean(axis=1)  # JPEG spreads a 1 px line's colour
    assert (excess > 40).sum() >= 8, np.sort(excess)[-10:]


def test_options_choose_images_and_are_checked(served: dict[str, Any]) -> None:
    url = f"{served['ws']}?token={served['token']}&images=disparity&quality=30&max_fps=2"
    with connect(url, open_timeout=30) as ws:
        header, images = receive_frame(ws)
        assert header["images"] == ["disparity"] and list(images) == ["disparity"]
    with connect(f"{served['ws']}?token={served['token']}&images=top", open_timeout=30) as ws:
        with pytest.raises(Exception) as closed:
            ws.recv(timeout=PATIENCE_S)
    assert "images must be" in str(closed.value)


def test_a_client_without_a_token_is_refused(served: dict[str, Any]) -> None:
    for query in ("", "?token=nonsense"):
        with pytest.raises(InvalidStatus) as refused:
            connect(served["ws"] + query, open_timeout=30).close()
        assert refused.value.response.status_code == 401


def test_a_stalled_client_does_not_stop_another(served: dict[str, Any]) -> None:
    url = f"{served['ws']}?token={served['token']}&quality=95"
    # one that stops reading at the socket (a tiny receive buffer, its library's queue full)
    port = int(url.split(":")[2].split("/")[0])
    tiny = socket.create_connection(("127.0.0.1", port))
    tiny.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    with (
        connect(url, sock=tiny, max_queue=1, ping_interval=None, open_timeout=30) as stalled,
        connect(url + "&ack=true", open_timeout=30) as slow,
    ):
        stalled.recv(timeout=PATIENCE_S)  # hello
        first, _ = receive_frame(slow)  # and no acknowledgement yet: a client still drawing
        with connect(url, open_timeout=30) as other:
            seen = [receive_frame(other)[0]["index"] for _ in range(4)]
        assert seen == sorted(seen) and len(set(seen)) == 4
        # the slow client is sent the newest frame when it is ready, not a backlog
        slow.send("ack")
        header, _ = receive_frame(slow)
        assert header["index"] >= seen[-1] > first["index"] + 2
        assert header["client"]["missed"] >= header["index"] - first["index"] - 2
        assert header["client"]["sent"] == 1


def test_settings_are_read_by_anyone_and_changed_by_operators(served: dict[str, Any]) -> None:
    client: httpx.Client = served["client"]
    roles = served["roles"]
    got = client.get("/api/live/settings", headers=roles["support"])
    assert got.status_code == 200, got.text
    assert got.json()["matcher"]["algorithm"] == "sgbm"
    change = {"matcher": {"num_disparities": 64, "min_disparity": 16, "algorithm": "bm"}}
    refused = client.put("/api/live/settings", json=change, headers=roles["support"])
    assert refused.status_code == 403
    response = client.put("/api/live/settings", json=change, headers=roles["operator"])
    assert response.status_code == 200, response.text
    assert response.json()["matcher"]["algorithm"] == "bm"
    assert response.json()["matcher"]["block_size"] == 5  # unchanged fields stay
    with connect(f"{served['ws']}?token={served['token']}", open_timeout=30) as ws:
        deadline = time.monotonic() + PATIENCE_S
        while receive_frame(ws)[0]["search"] != {"min_px": 16, "num": 64}:
            assert time.monotonic() < deadline, "the new search never showed"
    reset = {"matcher": {"num_disparities": None, "min_disparity": None, "algorithm": "sgbm"}}
    assert client.put("/api/live/settings", json=reset, headers=roles["admin"]).status_code == 200


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"matcher": {"block_size": 4}}, "block_size must be odd"),
        ({"matcher": {"block_size": True}}, "valid integer"),
        ({"matcher": {"range_m": [5, 1]}}, "0 < min < max"),
        ({"matcher": {"window": 3}}, "unknown matcher setting 'window'"),
        ({"speed": 1}, "unknown live setting 'speed'"),
        ({"enhance": {"attenuation_per_m": 9}}, "within 0..5"),
        ({"enhance": {"clahe": "yes"}}, "valid boolean"),
        ({"matcher": {"speckle_window_px": 10**12}}, "must be within +-2147483647"),
    ],
)
def test_bad_settings_are_422_with_a_clear_message(
    served: dict[str, Any], change: dict[str, Any], words: str
) -> None:
    client: httpx.Client = served["client"]
    before = client.get("/api/live/settings", headers=served["roles"]["support"]).json()
    response = client.put("/api/live/settings", json=change, headers=served["roles"]["operator"])
    assert response.status_code == 422, response.text
    assert words in json.dumps(response.json()["detail"])
    after = client.get("/api/live/settings", headers=served["roles"]["support"]).json()
    assert after == before


def test_non_finite_numbers_are_refused(served: dict[str, Any]) -> None:
    response = served["client"].put(
        "/api/live/settings",
        content=b'{"enhance": {"clahe_clip": 1e400}}',
        headers={**served["roles"]["operator"], "Content-Type": "application/json"},
    )
    assert response.status_code == 422, response.text
    assert "finite" in response.text


def test_measure_at_the_objects_gives_their_true_ranges(served: dict[str, Any]) -> None:
    client: httpx.Client = served["client"]
    headers = served["roles"]["support"]
    rig = SimRig(**RIG)
    truth = rig.truth()
    T_left_mount = invert(rig.T_cam_mount("left"))
    deadline = time.monotonic() + PATIENCE_S
    while client.get("/api/live/status", headers=headers).json()["last"] is None:
        assert time.monotonic() < deadline
        time.sleep(0.1)
    for obj in truth["objects"]:
        point = apply(T_left_mount, np.array(obj["position_m"])[None])
        ((x, y),) = rig.project("left", point)
        response = client.get("/api/live/measure", params={"x": x, "y": y}, headers=headers)
        assert response.status_code == 200, response.text
        body = response.json()
        expected = near_surface_range(obj, point[0])
        error = (body["range_m"] - expected) / expected
        assert abs(error) < 0.03, (obj["name"], body)
        assert 0 < body["range_sigma_m"] < 0.1 * body["range_m"]
        assert body["calibration"]["how"] == "exact"
    outside = client.get("/api/live/measure", params={"x": -50, "y": 10}, headers=headers)
    assert outside.status_code == 422 and "outside" in outside.json()["detail"]


def test_measure_a_rectified_pixel(served: dict[str, Any]) -> None:
    """``frame=rectified``: the pixel of the shown (rectified) left image or disparity, measured
    there directly: each object within 3 % of the truth, as its raw pixel measures."""
    client: httpx.Client = served["client"]
    headers = served["roles"]["support"]
    rig = SimRig(**RIG)
    T_left_mount = invert(rig.T_cam_mount("left"))
    deadline = time.monotonic() + PATIENCE_S
    while client.get("/api/live/status", headers=headers).json()["last"] is None:
        assert time.monotonic() < deadline
        time.sleep(0.1)
    for obj in rig.truth()["objects"]:
        point = apply(T_left_mount, np.array(obj["position_m"])[None])
        ((x, y),) = rig.project("left", point)
        raw = client.get("/api/live/measure", params={"x": x, "y": y}, headers=headers).json()
        xr, yr = raw["rectified_pixel"]
        response = client.get(
            "/api/live/measure", params={"x": xr, "y": yr, "frame": "rectified"}, headers=headers
        )
        assert response.status_code == 200, response.text
        body = response.json()
        assert body["frame"] == "rectified" and raw["frame"] == "raw"
        assert body["rectified_pixel"] == [xr, yr]
        assert body["pixel"] == pytest.approx([x, y], abs=0.05)
        expected = near_surface_range(obj, point[0])
        assert abs(body["range_m"] - expected) / expected < 0.03, (obj["name"], body)
        # the newest pair may be another frame of the (static) scene: the same range within 1 %
        assert body["range_m"] == pytest.approx(raw["range_m"], rel=0.01), obj["name"]
    width, height = RIG_SIZE
    for x, y in ((-1, 10), (width, 10), (10, height)):
        outside = client.get(
            "/api/live/measure", params={"x": x, "y": y, "frame": "rectified"}, headers=headers
        )
        assert outside.status_code == 422, outside.text
        assert f"outside the {width}x{height} rectified image" in outside.json()["detail"]
    # the left strip: the back wall there lies left of the right camera's view
    unseen = client.get(
        "/api/live/measure",
        params={"x": 2, "y": height // 2, "frame": "rectified"},
        headers=headers,
    )
    assert unseen.status_code == 422, unseen.text
    assert "no valid disparity" in unseen.json()["detail"]
    bad = client.get(
        "/api/live/measure", params={"x": 9, "y": 9, "frame": "warped"}, headers=headers
    )
    assert bad.status_code == 422 and "raw" in bad.text


def test_measure_without_a_calibration_or_a_pipeline(tmp_path: Path) -> None:
    from tests.backend.auth.auth_helpers import login

    settings = app_settings(tmp_path / "none", admin_password=ADMIN_PASSWORD)
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=60) as client:
        headers = login(client, "admin", ADMIN_PASSWORD)
        deadline = time.monotonic() + PATIENCE_S
        while True:
            response = client.get("/api/live/measure?x=10&y=10", headers=headers)
            if response.status_code != 503:
                break
            assert time.monotonic() < deadline
            time.sleep(0.1)
        assert response.status_code == 409, response.text
        assert "no calibration" in response.json()["detail"]
    settings = app_settings(tmp_path / "off", admin_password=ADMIN_PASSWORD, live=False)
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=60) as client:
        headers = login(client, "admin", ADMIN_PASSWORD)
        for path in ("/api/live/measure?x=1&y=1", "/api/live/settings"):
            assert client.get(path, headers=headers).status_code == 503
        token = headers["Authorization"].removeprefix("Bearer ")
        ws_url = base.replace("http://", "ws://") + f"/api/ws/live?token={token}"
        with connect(ws_url, open_timeout=30) as ws:
            with pytest.raises(Exception) as closed:
                ws.recv(timeout=PATIENCE_S)
        assert "off" in str(closed.value)
