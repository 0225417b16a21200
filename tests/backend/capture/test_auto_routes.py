"""The auto mode through the real app: the simulated board holds each pose for three pairs
(``view_every=3``), and the session keeps pairs by itself, one per steady new pose."""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, role_headers
from tests.backend.capture.test_capture_routes import SESSION
from tests.backend.jobs.jobs_app import HANG_S
from tests.backend.service_helpers import app_settings, running_app

pytestmark = pytest.mark.slow

CAMERAS = "sim://?target=chessboard&medium=air&scale=0.5&fps=5&view_every=3"


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """The running app showing a chessboard that stays still for three pairs at a time."""
    settings = app_settings(
        tmp_path_factory.mktemp("auto"),
        admin_password=ADMIN_PASSWORD,
        cameras=CAMERAS,
        medium="air",
        live=False,
    )
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=60) as client:
        yield {"client": client, "roles": role_headers(client)}


def test_the_auto_mode_keeps_steady_new_poses(served: dict[str, Any]) -> None:
    client, operator = served["client"], served["roles"]["operator"]
    session = client.post("/api/capture/sessions", json=SESSION, headers=operator).json()
    url = f"/api/capture/sessions/{session['id']}"
    assert client.post(url + "/auto", json={"on": True}, headers=operator).json()["auto"] is True
    deadline = time.monotonic() + HANG_S
    while (state := client.get(url, headers=operator).json())["pairs"] < 2:
        assert time.monotonic() < deadline, f"the auto mode kept no two pairs: {state}"
        time.sleep(0.1)
    stopped = client.post(url + "/auto", json={"on": False}, headers=operator).json()
    assert stopped["auto"] is False
    assert stopped["auto_checked"] > stopped["pairs"]  # the moving and repeated pairs were left
    seqs = [k["seq"] for k in stopped["kept"]]
    assert len(set(seqs)) == len(seqs)
    assert stopped["coverage"]["left"] is not None
    assert client.delete(url, headers=operator).status_code == 200
