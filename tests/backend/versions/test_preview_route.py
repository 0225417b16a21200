"""``GET /api/versions/{id}/rectified`` on versions it cannot rectify by: a 422 with one line.

The new user's first draft (repeated poses: T along y, a distortion term of 1236) came back as a
broken image in the wizard. Here three stereo versions share a dataset of OpenCV's pairs (640x480,
stored as an upload stores them): a sound ideal pinhole pair (200, a JPEG), the right camera to
the left (422 "cannot rectify ... the right camera must sit to the right ..."), and an extreme
distortion (422, its share of the rectified image from inside the raw one); never a 500 nor a
200 that is not an image. One app on a real port (``slow``).
"""

from __future__ import annotations

import copy
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import httpx
import numpy as np
import pytest

from backend.jobs.uploads import store_folder
from calib_store import versions
from calib_store.db import open_store
from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, role_headers
from tests.backend.live.helpers import pinhole_doc
from tests.backend.service_helpers import app_settings, running_app

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory, opencv_pairs: Path) -> Iterator[Any]:
    """The app, an operator's headers, and version ids: ``good``, ``swapped``, ``distorted``."""
    settings = app_settings(
        tmp_path_factory.mktemp("preview"), admin_password=ADMIN_PASSWORD, live=False
    )
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=60) as client:
        store = open_store(settings.data_dir, migrate=False)
        try:
            files = {p.name: p.read_bytes() for p in sorted(opencv_pairs.glob("*0[1-3].jpg"))}
            dataset = store_folder(store, files, notes="OpenCV pairs 01-03").dataset_id
            good = pinhole_doc(640, 480, fx=530.0, baseline_m=0.083)
            swapped = copy.deepcopy(good)
            swapped["T"] = [0.069, -0.339, 0.030]  # the new user's draft: along y
            distorted = copy.deepcopy(good)
            distorted["right"]["dist"] = [1236.0, 0.0, 0.0, 0.0, 0.0]
            ids = {}
            with store.transaction() as session:
                for name, doc in (("good", good), ("swapped", swapped), ("distorted", distorted)):
                    version = versions.save_version(
                        session, "default", "stereo", "air", doc, dataset=dataset, created_by="lab"
                    )
                    session.flush()
                    ids[name] = version.id
        finally:
            store.close()
        yield client, role_headers(client)["operator"], ids


def test_a_sound_version_is_a_jpeg(served: Any) -> None:
    client, operator, ids = served
    response = client.get(f"/api/versions/{ids['good']}/rectified", headers=operator)
    assert response.status_code == 200, response.text
    assert response.headers["content-type"] == "image/jpeg"
    image = cv2.imdecode(np.frombuffer(response.content, np.uint8), cv2.IMREAD_COLOR)
    assert image is not None and image.shape == (480, 1280, 3)
    assert response.headers["X-Pair"] == "01"


def test_versions_it_cannot_rectify_by_are_a_422_with_one_line(served: Any) -> None:
    client, operator, ids = served
    expected = {
        "swapped": "the right camera must sit to the right of the left one (a horizontal pair",
        "distorted": "of the rectified right image from inside the raw one",
    }
    for name, text in expected.items():
        for pair in ("", "?pair=02"):
            response = client.get(f"/api/versions/{ids[name]}/rectified{pair}", headers=operator)
            assert response.status_code == 422, (name, response.text)
            assert response.headers["content-type"] == "application/json"
            detail = response.json()["detail"]
            shown = "02" if pair else "01"
            assert detail.startswith(f"cannot rectify pair {shown} by version {ids[name]}: ")
            assert text in detail and "\n" not in detail and "Error" not in detail, detail
