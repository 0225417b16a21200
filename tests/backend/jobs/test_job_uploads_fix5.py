"""Uploads and job requests through the real app on 127.0.0.1, as the new-user trial of issue 5
made them: the shared OpenCV folder zipped as it is (its ``.yml`` and ``.xml`` files skipped and
listed), the dataset id of the answer, and a curve job with too few points refused at once."""

from __future__ import annotations

import io
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from backend.calibration.curve import MIN_POINTS
from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, role_headers
from tests.backend.jobs.jobs_app import upload, zip_of
from tests.backend.service_helpers import app_settings, running_app


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    settings = app_settings(
        tmp_path_factory.mktemp("uploads"), admin_password=ADMIN_PASSWORD, live=False
    )
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=60) as client:
        yield {"client": client, "operator": role_headers(client)["operator"]}


def _zip_r(folder: Path) -> bytes:
    """What ``zip -r NAME.zip NAME`` makes of a folder: every file, under the folder's name."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for path in sorted(p for p in folder.rglob("*") if p.is_file()):
            archive.write(path, f"{folder.name}/{path.relative_to(folder)}")
    return buffer.getvalue()


def test_the_shared_opencv_folder_uploads_as_it_is(
    served: dict[str, Any], opencv_pairs: Path
) -> None:
    response = upload(served["client"], served["operator"], _zip_r(opencv_pairs))
    assert response.status_code == 201, response.text
    data = response.json()
    assert len(data["pairs"]) == 13 and len(data["files"]) == 26
    assert isinstance(data["dataset"], int)
    assert data["skipped"] == [
        "opencv_stereo_chessboard/calibration.yml",
        "opencv_stereo_chessboard/intrinsics.yml",
        "opencv_stereo_chessboard/left_intrinsics.yml",
        "opencv_stereo_chessboard/stereo_calib.xml",
    ]
    assert not any(name.endswith((".yml", ".xml")) for name in data["files"])


def test_what_is_not_a_text_document_is_still_refused(
    served: dict[str, Any], opencv_pairs: Path
) -> None:
    jpg = (opencv_pairs / "left01.jpg").read_bytes()
    pair = {"left01.jpg": jpg, "right01.jpg": jpg}
    cases = {
        "a program": ({**pair, "tool.exe": b"MZ..."}, 400, "tool.exe: not an image"),
        "a fake image": ({**pair, "left02.jpg": b"calibration: 1"}, 400, "not one"),
        "traversal": ({**pair, "../notes.txt": b"x"}, 400, "climbs out"),
        "only documents": ({"README.md": b"x", "c.yml": b"x"}, 400, "holds no images"),
    }
    for name, (files, status, text) in cases.items():
        response = upload(served["client"], served["operator"], zip_of(files), name=f"{name}.zip")
        assert response.status_code == status, f"{name}: {response.text}"
        assert text in response.json()["detail"], f"{name}: {response.text}"
    with_notes = upload(served["client"], served["operator"], zip_of({**pair, "notes.txt": b"x"}))
    assert with_notes.status_code == 201, with_notes.text
    assert with_notes.json()["skipped"] == ["notes.txt"]
    assert with_notes.json()["files"] == ["left01.jpg", "right01.jpg"]


def test_a_curve_job_with_too_few_points_is_refused_at_once(
    served: dict[str, Any], opencv_pairs: Path
) -> None:
    jpg = (opencv_pairs / "left01.jpg").read_bytes()
    files = {f"{side}{k:02d}.jpg": jpg for k in range(1, 5) for side in ("left", "right")}
    dataset = upload(served["client"], served["operator"], zip_of(files)).json()["dataset"]
    body = {"kind": "curve", "dataset": dataset, "background": "01"}
    few = {f"{k:02d}": float(k) for k in range(2, 2 + MIN_POINTS - 1)}  # 2 points
    response = served["client"].post(
        "/api/jobs", json={**body, "distances": few}, headers=served["operator"]
    )
    assert response.status_code == 422, response.text
    [error] = response.json()["detail"]
    assert error["loc"] == ["body", "distances"]
    assert f"at least {MIN_POINTS} target pairs" in error["msg"]
    same = {"02": 1.0, "03": 1.0, "04": 1.0}
    response = served["client"].post(
        "/api/jobs", json={**body, "distances": same}, headers=served["operator"]
    )
    assert response.status_code == 422 and "at 1 distance(s)" in response.text
    enough = {"02": 1.0, "03": 2.0, "04": 3.0}
    response = served["client"].post(
        "/api/jobs", json={**body, "distances": enough}, headers=served["operator"]
    )
    assert response.status_code == 201, response.text
    job = response.json()["id"]  # no target in these images: the worker would fail it later
    served["client"].post(f"/api/jobs/{job}/cancel", headers=served["operator"])
