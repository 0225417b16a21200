"""``GET /api/datasets`` and ``GET /api/datasets/{id}`` through the real app on 127.0.0.1:
uploads listed newest first with their origin, pair and file counts, paging, the pair names of
one dataset, the job that ran on a dataset and the version made from it, roles."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, role_headers
from tests.backend.jobs.jobs_app import stereo_job, upload, wait_job, zip_folder, zip_of
from tests.backend.service_helpers import app_settings, running_app

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """The running app, a client and a user of each role."""
    settings = app_settings(
        tmp_path_factory.mktemp("datasets"), admin_password=ADMIN_PASSWORD, live=False
    )
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=60) as client:
        yield {"client": client, "roles": role_headers(client)}


def _upload(served: dict[str, Any], data: bytes, name: str) -> int:
    response = upload(served["client"], served["roles"]["operator"], data, name)
    assert response.status_code == 201, response.text
    dataset: int = response.json()["dataset"]
    return dataset


def test_datasets_are_listed_newest_first_with_origin_and_counts(
    served: dict[str, Any], opencv_pairs: Path
) -> None:
    client, support = served["client"], served["roles"]["support"]
    first = _upload(served, zip_folder(opencv_pairs), "spots.zip")
    three = {
        f"{side}{n:02d}.jpg": (opencv_pairs / f"{side}{n:02d}.jpg").read_bytes()
        for n in (1, 2, 3)
        for side in ("left", "right")
    }
    second = _upload(served, zip_of(three), "three.zip")

    response = client.get("/api/datasets", headers=support)
    assert response.status_code == 200, response.text
    rows = response.json()
    assert [r["id"] for r in rows][:2] == [second, first]
    assert response.headers["X-Total-Count"] == str(len(rows))
    newest, older = rows[0], rows[1]
    assert newest["notes"] == "upload of three.zip by operator"
    assert (newest["pair_count"], newest["file_count"]) == (3, 6)
    assert older["notes"] == "upload of spots.zip by operator"
    assert (older["pair_count"], older["file_count"]) == (13, 26)
    assert newest["jobs"] == [] and newest["versions"] == []
    assert newest["created_at"].endswith("Z") and newest["created_at"] >= older["created_at"]
    assert "pairs" not in newest  # the names are in GET /api/datasets/{id}

    paged = client.get("/api/datasets", params={"limit": 1, "offset": 1}, headers=support)
    assert [r["id"] for r in paged.json()] == [first]
    assert paged.headers["X-Total-Count"] == str(len(rows))

    detail = client.get(f"/api/datasets/{second}", headers=support).json()
    assert detail["pairs"] == ["01", "02", "03"] and detail["pair_count"] == 3
    assert detail["files"] == sorted(three) and detail["file_count"] == 6

    missing = client.get("/api/datasets/999999", headers=support)
    assert missing.status_code == 404 and "no dataset 999999" in missing.json()["detail"]
    assert client.get("/api/datasets", params={"limit": 0}, headers=support).status_code == 422
    assert client.get("/api/datasets").status_code == 401


def test_a_dataset_names_the_job_that_ran_on_it_and_the_version_made_from_it(
    served: dict[str, Any], opencv_pairs: Path
) -> None:
    client, operator, lab = served["client"], served["roles"]["operator"], served["roles"]["lab"]
    dataset = _upload(served, zip_folder(opencv_pairs), "opencv.zip")
    queued = stereo_job(client, operator, dataset, medium="air")
    ended = ("finished", "failed", "cancelled")
    job = wait_job(client, operator, queued["id"], lambda j: j["state"] in ended, "its end")
    assert job["state"] == "finished", job
    version = job["result_version_id"]

    row = client.get(f"/api/datasets/{dataset}", headers=lab).json()
    assert row["jobs"] == [job["id"]] and row["versions"] == [version]
    own = client.get(f"/api/versions/{version}", headers=lab).json()["dataset"]
    copied = client.get(f"/api/datasets/{own}", headers=lab).json()
    assert copied["versions"] == [version] and copied["jobs"] == []
    assert copied["notes"].startswith(f"stereo job {job['id']}")
    assert copied["pair_count"] == 13
    newest = client.get("/api/datasets", params={"limit": 1}, headers=lab).json()
    assert [r["id"] for r in newest] == [own]
