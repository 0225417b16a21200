"""``/api/versions`` for the dashboard: lineage, deleting a draft, the time filters and the backup
download, through the real app on a real port (and, for the backup's refusal, on PostgreSQL)."""

from __future__ import annotations

import datetime
import io
import json
import tarfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from calib_store import audit, backup
from calib_store.backup import SERVER_TOOLS
from calib_store.db import open_store
from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, login, role_headers
from tests.backend.service_helpers import app_settings, running_app
from tests.calib_store.pg_server import postgres_base, postgres_url
from tests.calib_store.store_docs import stereo_doc

__all__ = ["postgres_base", "postgres_url"]

Served = dict[str, Any]


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    """The running app (no live pipeline), a client, a logged-in user of each role."""
    settings = app_settings(
        tmp_path_factory.mktemp("extras"), admin_password=ADMIN_PASSWORD, live=False
    )
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=30) as client:
        yield {"client": client, "roles": role_headers(client), "settings": settings}


def _call(served: Served, method: str, path: str, role: str, **kwargs: Any) -> httpx.Response:
    client: httpx.Client = served["client"]
    return client.request(method, path, headers=served["roles"][role], **kwargs)


def _import(served: Served, rig: str, *, parent: int | None = None, fx: float = 1625.0) -> int:
    fields = {"rig": rig} if parent is None else {"parent": str(parent)}
    content = json.dumps(stereo_doc(fx=fx)).encode()
    response = _call(
        served,
        "POST",
        "/api/versions/import",
        "lab",
        files={"file": ("c.json", content)},
        data=fields,
    )
    assert response.status_code == 201, response.text
    return int(response.json()["id"])


def _ids(rows: list[dict[str, Any]]) -> list[int]:
    return [row["id"] for row in rows]


def test_lineage_gives_ancestors_and_every_descendant(served: Served) -> None:
    a = _import(served, "tree")
    b = _import(served, "tree", parent=a, fx=1626.0)
    c = _import(served, "tree", parent=b, fx=1627.0)
    d = _import(served, "tree", parent=a, fx=1628.0)

    middle = _call(served, "GET", f"/api/versions/{b}/lineage", "support").json()
    assert middle["id"] == b
    assert _ids(middle["ancestors"]) == [b, a] and _ids(middle["descendants"]) == [c]
    top = _call(served, "GET", f"/api/versions/{a}/lineage", "operator").json()
    assert _ids(top["ancestors"]) == [a] and _ids(top["descendants"]) == [b, c, d]
    assert [v["parent"] for v in top["descendants"]] == [a, b, a]  # the tree, from the parents
    leaf = _call(served, "GET", f"/api/versions/{c}/lineage", "support").json()
    assert _ids(leaf["ancestors"]) == [c, b, a] and leaf["descendants"] == []
    # the same ancestors as the version's own view and the CLI's `store lineage`
    assert _call(served, "GET", f"/api/versions/{c}", "support").json()["lineage"] == [c, b, a]
    missing = _call(served, "GET", "/api/versions/999999/lineage", "support")
    assert (
        missing.status_code == 404 and missing.json()["detail"] == "no calibration version 999999"
    )


def test_a_draft_is_deleted_and_nothing_else_is(served: Served) -> None:
    a = _import(served, "delete")
    b = _import(served, "delete", parent=a, fx=1630.0)
    approved = _import(served, "delete", fx=1631.0)
    assert _call(served, "POST", f"/api/versions/{approved}/approve", "lab").status_code == 200

    for role in ("operator", "support"):
        refused = _call(served, "DELETE", f"/api/versions/{b}", role)
        assert refused.status_code == 403, refused.text
    parent = _call(served, "DELETE", f"/api/versions/{a}", "lab")
    assert parent.status_code == 409
    assert (
        parent.json()["detail"] == f"version {a} has derived versions ({b}): it cannot be deleted"
    )
    not_draft = _call(served, "DELETE", f"/api/versions/{approved}", "lab")
    assert not_draft.status_code == 409 and "only a draft can be deleted" in not_draft.text

    deleted = _call(served, "DELETE", f"/api/versions/{b}", "lab")
    assert deleted.status_code == 200, deleted.text
    assert deleted.json()["deleted"]["id"] == b and deleted.json()["deleted"]["state"] == "draft"
    assert _call(served, "GET", f"/api/versions/{b}", "support").status_code == 404
    assert _call(served, "DELETE", f"/api/versions/{b}", "lab").status_code == 404
    assert _call(served, "DELETE", f"/api/versions/{a}", "admin").status_code == 200  # now a leaf
    listed = _call(served, "GET", "/api/versions?rig=delete", "support").json()
    assert _ids(listed) == [approved]

    store = open_store(served["settings"].data_dir, migrate=False)
    try:
        with store.sessions() as session:
            found = audit.entries(session, action_prefix="version.delete")
            lines = [(line.who, line.before_id) for line in reversed(found)]
    finally:
        store.close()
    assert lines == [("lab", b), ("admin", a)]


def test_the_list_carries_each_version_s_metric_summary(served: Served) -> None:
    a = _import(served, "summary")
    b = _import(served, "summary", parent=a, fx=1630.0)
    listed = _call(served, "GET", "/api/versions?rig=summary", "support").json()
    assert _ids(listed) == [a, b]
    shown = _call(served, "GET", f"/api/versions/{b}", "support").json()
    full = shown["metrics"]
    summary = listed[1]["metrics"]
    assert summary["rms_px"] == full["rms_px"] == 0.2 and summary["epipolar_rms_px"] == 0.1
    # only the top-level numbers: no per-view table, no nested figures, no lists
    assert all(isinstance(value, float) for value in summary.values())
    assert set(summary) == {k for k, v in full.items() if isinstance(v, int | float)}
    assert set(listed[1]) - {"metrics"} == set(shown) - {"metrics", "parameters", "lineage"}

    assert _call(served, "POST", f"/api/versions/{a}/activate", "lab").status_code == 200
    assert _call(served, "POST", f"/api/versions/{b}/activate", "lab").status_code == 200
    history = _call(served, "GET", "/api/versions/history?rig=summary", "support").json()
    assert [(h["action"], h["version"], h["previous"], h["by"]) for h in history] == [
        ("activate", a, None, "lab"),
        ("activate", b, a, "lab"),
    ]
    assert all(h["at"].endswith("+00:00") for h in history)


def test_the_summary_counts_a_version_s_warnings() -> None:
    from backend.versions.operations import metric_summary

    summary = metric_summary({"rms_px": 0.3, "warnings": ["epipolar RMS 3 px", "k3 = 9"]})
    assert summary == {"rms_px": 0.3, "warning_count": 2.0}
    assert metric_summary({"rms_px": 0.3, "warnings": []})["warning_count"] == 0.0
    assert "warning_count" not in metric_summary({"rms_px": 0.3})  # older versions: no checks


def test_since_until_and_method_filter_the_list(served: Served) -> None:
    first = _import(served, "times")
    second = _import(served, "times", fx=1640.0)
    now = datetime.datetime.now(datetime.UTC)
    hour = datetime.timedelta(hours=1)

    def listed(query: str) -> list[int]:
        response = _call(served, "GET", f"/api/versions?rig=times&{query}", "support")
        assert response.status_code == 200, response.text
        return _ids(response.json())

    stamp = (now - hour).strftime("%Y-%m-%dT%H:%M")
    assert listed(f"since={stamp}") == [first, second]  # a naive time is UTC
    assert listed(f"since={(now + hour).isoformat()}".replace("+", "%2B")) == []
    assert listed(f"until={(now - hour).strftime('%Y-%m-%dT%H:%M:%SZ')}") == []
    assert listed(f"until={now.date().isoformat()}") == [first, second]  # the whole day
    assert listed(f"since={now.date().isoformat()}&until={now.date().isoformat()}") == [
        first,
        second,
    ]
    yesterday = (now - datetime.timedelta(days=1)).date().isoformat()
    assert listed(f"until={yesterday}") == []
    assert listed("method=chessboard&limit=1") == [second]  # a json document of calibrate stereo
    assert listed("method=maris") == []

    for name, value in (("since", "yesterday"), ("until", "12345"), ("since", "2026-13-01")):
        response = _call(served, "GET", f"/api/versions?{name}={value}", "support")
        assert response.status_code == 422, response.text
        (error,) = response.json()["detail"]
        assert error["loc"] == ["query", name] and "not a date" in error["msg"]


def test_an_admin_downloads_a_backup_that_restores(served: Served, tmp_path: Path) -> None:
    kept = _import(served, "backup")
    for role in ("operator", "support", "lab"):
        assert _call(served, "GET", "/api/versions/backup", role).status_code == 403
    response = _call(served, "GET", "/api/versions/backup", "admin")
    assert response.status_code == 200, response.text
    assert response.headers["content-type"] == "application/gzip"
    disposition = response.headers["content-disposition"]
    assert disposition.startswith('attachment; filename="vergecal-backup-')
    assert disposition.endswith('.tar.gz"')

    with tarfile.open(fileobj=io.BytesIO(response.content), mode="r:gz") as archive:
        names = archive.getnames()
        top = names[0].split("/")[0]
        assert all(name.split("/")[0] == top for name in names)
        archive.extractall(tmp_path, filter="data")
    report = backup.restore(tmp_path / "restored", tmp_path / top)
    assert report.versions == int(response.headers["x-backup-versions"]) >= 1
    assert report.blobs == int(response.headers["x-backup-blobs"]) >= 1
    store = open_store(tmp_path / "restored", migrate=False)
    try:
        with store.sessions() as session:
            from calib_store import versions

            assert versions.get_version(session, kept).rig.name == "backup"
    finally:
        store.close()


@pytest.mark.slow
def test_the_backup_of_a_postgresql_store_is_409_with_the_cli_message(
    tmp_path: Path, postgres_url: str
) -> None:
    settings = app_settings(
        tmp_path, admin_password=ADMIN_PASSWORD, database_url=postgres_url, live=False
    )
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=30) as client:
        admin = login(client, "admin", ADMIN_PASSWORD)
        response = client.get("/api/versions/backup", headers=admin)
    assert response.status_code == 409
    assert response.json()["detail"] == SERVER_TOOLS


def test_the_cli_lists_with_the_same_time_filters(tmp_path: Path) -> None:
    import subprocess
    import sys

    from backend.calibration.documents import read_document
    from backend.versions import operations

    store = open_store(tmp_path / "var")
    source = tmp_path / "c.json"
    source.write_text(json.dumps(stereo_doc()))
    with store.transaction() as session:
        made = operations.import_document(
            session,
            store.blobs_dir,
            read_document(source, None),
            [source],
            source_name="c.json",
            by="lab",
            code_version="test",
            rig="cli",
        )
    store.close()
    today = datetime.datetime.now(datetime.UTC).date()
    vergecal = str(Path(sys.executable).with_name("vergecal"))

    def listed(*args: str) -> subprocess.CompletedProcess[str]:
        command = [vergecal, "store", "list", "--data-dir", str(tmp_path / "var"), *args]
        return subprocess.run(command, capture_output=True, text=True, timeout=60)

    whole_day = listed("--json", "--since", today.isoformat(), "--until", today.isoformat())
    assert whole_day.returncode == 0, whole_day.stderr
    assert _ids(json.loads(whole_day.stdout)) == [made["id"]]
    before = listed("--json", "--until", (today - datetime.timedelta(days=1)).isoformat())
    assert json.loads(before.stdout) == []
    bad = listed("--until", "yesterday")
    assert bad.returncode == 2 and "not a date: 'yesterday'" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1
