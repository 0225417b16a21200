"""``/api/versions`` through the real app on a real port: the life of a version, exports and
imports back, refusals, and the roles (by real HTTP requests on 127.0.0.1)."""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import httpx
import pytest

from backend.config import Settings
from calib_store import audit
from calib_store.db import open_store
from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, role_headers
from tests.backend.calibration.test_verged import write_verged_model
from tests.backend.service_helpers import app_settings, running_app
from tests.calib_store.store_docs import stereo_doc

Served = dict[str, Any]


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    """The running app, a client, a logged-in user of each role and the settings."""
    settings = app_settings(tmp_path_factory.mktemp("versions"), admin_password=ADMIN_PASSWORD)
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=30) as client:
        yield {"client": client, "roles": role_headers(client), "settings": settings}


def _import(
    served: Served, name: str, content: bytes, *, role: str = "lab", **fields: str
) -> httpx.Response:
    client: httpx.Client = served["client"]
    return client.post(
        "/api/versions/import",
        files={"file": (name, content)},
        data=fields,
        headers=served["roles"][role],
    )


def _doc_bytes(**changes: Any) -> bytes:
    return json.dumps(stereo_doc(**changes)).encode()


def _count(served: Served) -> int:
    response = served["client"].get("/api/versions", headers=served["roles"]["support"])
    assert response.status_code == 200, response.text
    return len(response.json())


def _post(served: Served, path: str, role: str = "lab", **kwargs: Any) -> httpx.Response:
    return served["client"].post(path, headers=served["roles"][role], **kwargs)


def _get(served: Served, path: str, role: str = "support", **kwargs: Any) -> httpx.Response:
    return served["client"].get(path, headers=served["roles"][role], **kwargs)


def test_the_life_of_a_version(served: Served) -> None:
    rig = "life"
    first = _import(served, "a.json", _doc_bytes(), rig=rig, notes="tank, 20 views")
    assert first.status_code == 201, first.text
    a = first.json()
    assert (a["rig"], a["kind"], a["medium"], a["state"]) == (rig, "stereo", "air", "draft")
    assert a["created_by"] == "lab" and a["notes"] == "tank, 20 views" and a["same_as"] == []
    b = _import(served, "b.json", _doc_bytes(baseline_m=0.2929), rig=rig).json()

    listed = _get(served, f"/api/versions?rig={rig}").json()
    assert [v["id"] for v in listed] == [a["id"], b["id"]]
    assert [v["id"] for v in _get(served, f"/api/versions?rig={rig}&limit=1").json()] == [b["id"]]
    assert _get(served, f"/api/versions?rig={rig}&state=active").json() == []

    shown = _get(served, f"/api/versions/{a['id']}").json()
    assert shown["parameters"]["baseline_m"] == pytest.approx(0.29)
    assert shown["metrics"]["rms_px"] == pytest.approx(0.2)
    assert shown["lineage"] == [a["id"]]

    diff = _get(served, f"/api/versions/{a['id']}/diff/{b['id']}").json()
    assert (diff["a"], diff["b"], diff["warnings"]) == (a["id"], b["id"], [])
    assert [r["percent"] for r in diff["range_changes"]] == pytest.approx([1.0] * 3, abs=1e-6)

    assert _post(served, f"/api/versions/{a['id']}/approve").json()["version"]["state"] == (
        "approved"
    )
    assert _post(served, f"/api/versions/{a['id']}/approve").status_code == 409
    activated = _post(served, f"/api/versions/{a['id']}/activate").json()
    assert activated["activation"]["previous"] is None
    activated = _post(served, f"/api/versions/{b['id']}/activate").json()  # a draft: approved
    assert activated["version"]["state"] == "active"
    assert activated["activation"]["previous"] == a["id"]
    assert _post(served, f"/api/versions/{b['id']}/activate").status_code == 409

    back = _post(served, "/api/versions/rollback", json={"rig": rig})
    assert back.status_code == 200, back.text
    assert back.json()["version"]["id"] == a["id"]
    assert back.json()["activation"]["action"] == "rollback"
    refused = _post(served, "/api/versions/rollback", json={"rig": rig})
    assert refused.status_code == 409 and "roll back" in refused.json()["detail"]

    retired = _post(served, f"/api/versions/{a['id']}/retire").json()
    assert retired["version"]["state"] == "retired"
    history = _get(served, f"/api/versions/history?rig={rig}").json()
    assert [(h["action"], h["version"], h["by"]) for h in history] == [
        ("activate", a["id"], "lab"),
        ("activate", b["id"], "lab"),
        ("rollback", a["id"], "lab"),
        ("retire", a["id"], "lab"),
    ]

    settings: Settings = served["settings"]
    store = open_store(settings.data_dir, url=settings.database_url)
    try:
        with store.sessions() as session:
            lines = audit.entries(session, action_prefix="version.")
            whos = {(e.action, e.who) for e in lines if e.after_id in (a["id"], b["id"])}
    finally:
        store.close()
    assert ("version.activate", "lab") in whos and ("version.retire", "lab") in whos


def test_a_water_version_warns_in_the_diff_and_admin_may_import(served: Served) -> None:
    air = _import(served, "air.json", _doc_bytes(), rig="media").json()
    water = _import(served, "w.json", _doc_bytes(medium="water", fx=2160.0), role="admin").json()
    assert water["rig"] == "default" and water["created_by"] == "admin"
    diff = _get(served, f"/api/versions/{air['id']}/diff/{water['id']}").json()
    assert any("different media" in w for w in diff["warnings"])
    assert any("rig" in w for w in diff["warnings"])


def test_export_each_format_and_import_back(served: Served, tmp_path: Path) -> None:
    version = _import(served, "x.json", _doc_bytes(fx=1610.5), rig="export").json()
    url = f"/api/versions/{version['id']}/export"
    exported: dict[str, httpx.Response] = {}
    for fmt in ("opencv", "ros", "kalibr", "json"):
        response = _get(served, url, params={"format": fmt})
        assert response.status_code == 200, response.text
        assert "attachment" in response.headers["content-disposition"]
        exported[fmt] = response

    opencv = tmp_path / "calib.yaml"
    opencv.write_bytes(exported["opencv"].content)
    storage = cv2.FileStorage(str(opencv), cv2.FILE_STORAGE_READ)
    assert storage.getNode("M1").mat()[0, 0] == pytest.approx(1610.5)
    storage.release()
    with zipfile.ZipFile(io.BytesIO(exported["ros"].content)) as archive:
        assert sorted(archive.namelist()) == ["left.yaml", "right.yaml"]
    assert exported["json"].json()["left"]["K"][0][0] == pytest.approx(1610.5)

    names = {"opencv": "c.yaml", "ros": "c.zip", "kalibr": "camchain.yaml", "json": "c.json"}
    for fmt, response in exported.items():
        back = _import(served, names[fmt], response.content, rig="export", medium="air")
        assert back.status_code == 201, f"{fmt}: {back.text}"
        shown = _get(served, f"/api/versions/{back.json()['id']}").json()
        assert shown["parameters"]["left"]["K"][0][0] == pytest.approx(1610.5), fmt
        assert shown["dataset"] is not None
    assert _get(served, url, params={"format": "pdf"}).status_code == 422


def test_a_verged_model_exports_as_json_only(served: Served, tmp_path: Path) -> None:
    model = write_verged_model(tmp_path / "m.json").read_bytes()
    version = _import(served, "m.json", model, rig="verged").json()
    assert (version["kind"], version["verge_steps"]) == ("verged_model", [-3, -2, -1, 0])
    url = f"/api/versions/{version['id']}/export"
    assert _get(served, url, params={"format": "json"}).json()["kind"] == "verged_model"
    for fmt in ("opencv", "ros", "kalibr"):
        response = _get(served, url, params={"format": fmt})
        assert response.status_code == 422, response.text
        [error] = response.json()["detail"]
        assert error["loc"] == ["query", "format"] and "json only" in error["msg"]


def test_bad_files_are_one_4xx_and_store_nothing(served: Served) -> None:
    before = _count(served)
    bad = {
        "empty.json": b"",
        "text.txt": b"hello",
        "broken.json": b"{not json",
        "array.json": b"[1, 2]",
        "no-k.json": json.dumps({**stereo_doc(), "left": {"dist": [0.0] * 5}}).encode(),
        "curve.json": json.dumps({"kind": "distance_curve", "a": 1.0, "b": "x"}).encode(),
        "other.zip": _zip({"notes.txt": b"x"}),
    }
    for name, content in bad.items():
        response = _import(served, name, content)
        assert response.status_code == 422, f"{name}: {response.status_code} {response.text}"
        [error] = response.json()["detail"]  # one error, naming the file field
        assert error["loc"] == ["body", "file"], error
        assert "\n" not in error["msg"] and "vergecal-import" not in error["msg"], error
    assert _import(served, "a.json", _doc_bytes(), medium="water").status_code == 422
    assert _import(served, "big.json", b" " * (4 * 1024 * 1024 + 1)).status_code == 413
    assert _import(served, "a.json", _doc_bytes(), parent="999999").status_code == 404
    assert _import(served, "a.json", _doc_bytes(), medium="mud").status_code == 422
    assert _count(served) == before


def test_unknown_ids_and_refused_changes(served: Served) -> None:
    assert _get(served, "/api/versions/999999").status_code == 404
    assert _get(served, "/api/versions/1/diff/999999").status_code == 404
    assert _get(served, "/api/versions/0").status_code == 422
    assert _post(served, "/api/versions/999999/activate").status_code == 404
    missing = _post(served, "/api/versions/rollback", json={"rig": "no-such-rig"})
    assert missing.status_code == 404 and "no rig named" in missing.json()["detail"]
    assert _get(served, "/api/versions/history").status_code == 422  # rig is required


def test_only_lab_and_admin_change_versions(served: Served) -> None:
    version = _import(served, "r.json", _doc_bytes(), rig="roles").json()
    changes = [
        f"/api/versions/{version['id']}/approve",
        f"/api/versions/{version['id']}/activate",
        f"/api/versions/{version['id']}/retire",
    ]
    before = _count(served)
    for role in ("operator", "support"):
        for path in changes:
            assert _post(served, path, role=role).status_code == 403, f"{role} {path}"
        rollback = _post(served, "/api/versions/rollback", role=role, json={"rig": "roles"})
        assert rollback.status_code == 403
        assert _import(served, "r.json", _doc_bytes(), role=role).status_code == 403
        assert _get(served, f"/api/versions/{version['id']}", role=role).status_code == 200
    assert _count(served) == before
    assert _get(served, f"/api/versions/{version['id']}").json()["state"] == "draft"
    assert served["client"].get("/api/versions").status_code == 401


def _zip(members: dict[str, bytes]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name, content in members.items():
            archive.writestr(name, content)
    return buffer.getvalue()
