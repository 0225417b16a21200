"""Export and import back through the real app on a real port: the verge position survives a
json round trip and can be given to the formats that cannot hold it, ``same_as`` compares the
calibration and its position, a kalibr refusal says why without a server path, and a diff warns
of other image sizes (the new-user trial of issue 5)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, role_headers
from tests.backend.calibration.test_verged import write_verged_model
from tests.backend.cli.store_cli import DATABASE_URL, Cli
from tests.backend.service_helpers import app_settings, running_app
from tests.calib_store.store_docs import stereo_doc

Served = dict[str, Any]
NAMES = {"opencv": "c.yaml", "ros": "c.zip", "kalibr": "camchain.yaml", "json": "c.json"}


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    settings = app_settings(tmp_path_factory.mktemp("round"), admin_password=ADMIN_PASSWORD)
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=30) as client:
        yield {"client": client, "roles": role_headers(client)}


@pytest.fixture
def cli(tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> Cli:
    """``vergecal store`` in-process on a SQLite store in ``tmp_path/var``."""
    monkeypatch.delenv(DATABASE_URL, raising=False)
    return Cli(tmp_path / "var", capsys)


def _import(served: Served, name: str, content: bytes, **fields: Any) -> httpx.Response:
    return served["client"].post(
        "/api/versions/import",
        files={"file": (name, content)},
        data={k: str(v) for k, v in fields.items()},
        headers=served["roles"]["lab"],
    )


def _export(served: Served, version_id: int, fmt: str) -> httpx.Response:
    return served["client"].get(
        f"/api/versions/{version_id}/export",
        params={"format": fmt},
        headers=served["roles"]["support"],
    )


def _no_k3(**changes: Any) -> dict[str, Any]:
    """A stereo document every format holds (k3 = 0)."""
    return stereo_doc(**changes)


def test_the_verge_position_survives_a_json_round_trip(served: Served) -> None:
    doc = json.dumps(_no_k3(fx=1601.0)).encode()
    first = _import(served, "a.yaml.json", doc, rig="verge", verge_steps=0)
    assert first.status_code == 201, first.text
    v1 = first.json()
    assert v1["verge_steps"] == 0 and v1["same_as"] == []

    exported = _export(served, v1["id"], "json")
    assert exported.status_code == 200, exported.text
    assert exported.json()["verge_steps"] == 0 and exported.json()["medium"] == "air"
    back = _import(served, "exp.json", exported.content, rig="verge").json()
    assert (back["verge_steps"], back["medium"], back["method"]) == (0, "air", "chessboard")
    assert back["same_as"] == [v1["id"]]

    refused = _import(served, "exp.json", exported.content, rig="verge", verge_steps=3)
    assert refused.status_code == 422, refused.text
    assert "says 0 but verge position 3" in refused.json()["detail"][0]["msg"]


def test_a_verged_model_takes_no_verge_position(served: Served, tmp_path: Path) -> None:
    model = write_verged_model(tmp_path / "m.json").read_bytes()
    refused = _import(served, "m.json", model, rig="verged", verge_steps=0)
    assert refused.status_code == 422, refused.text
    assert "holds its own verge positions" in refused.json()["detail"][0]["msg"]


@pytest.mark.parametrize("fmt", ["opencv", "ros", "kalibr"])
def test_the_other_formats_take_the_position_at_import(served: Served, fmt: str) -> None:
    rig = f"verge-{fmt}"
    fx = 1602.0 + ["opencv", "ros", "kalibr"].index(fmt)  # not the same as another test's
    v1 = _import(served, "a.json", json.dumps(_no_k3(fx=fx)).encode(), rig=rig, verge_steps=-2)
    assert v1.status_code == 201, v1.text
    exported = _export(served, v1.json()["id"], fmt)
    assert exported.status_code == 200, exported.text

    unknown = _import(served, NAMES[fmt], exported.content, rig=rig, medium="air").json()
    assert unknown["verge_steps"] is None
    assert unknown["same_as"] == []  # another position (none recorded): not the same
    given = _import(served, NAMES[fmt], exported.content, rig=rig, medium="air", verge_steps=-2)
    assert given.status_code == 201, given.text
    assert given.json()["verge_steps"] == -2
    assert given.json()["same_as"] == [v1.json()["id"]]  # the RMS values lost do not count

    too_far = _import(served, NAMES[fmt], exported.content, rig=rig, verge_steps=20000)
    assert too_far.status_code == 422


def test_a_kalibr_refusal_says_why_without_a_server_path(served: Served) -> None:
    doc = _no_k3()
    for side in ("left", "right"):
        doc[side]["dist"][4] = 0.163
    version = _import(served, "k3.json", json.dumps(doc).encode(), rig="kalibr").json()
    refused = _export(served, version["id"], "kalibr")
    assert refused.status_code == 422, refused.text
    [error] = refused.json()["detail"]
    message = error["msg"]
    assert error["loc"] == ["query", "format"]
    assert message.startswith(f"cannot export to version-{version['id']}-kalibr.yaml: ")
    assert "kalibr's radtan model has no k3; this calibration has k3 = 0.163" in message
    assert "export as opencv or json" in message
    assert "/tmp" not in message and "vergecal-export" not in message
    assert _export(served, version["id"], "opencv").status_code == 200


def test_a_diff_warns_of_other_image_sizes(served: Served) -> None:
    a = _import(served, "a.json", json.dumps(stereo_doc()).encode(), rig="sizes").json()
    other = stereo_doc()
    other["image_size"] = [640, 480]
    b = _import(served, "b.json", json.dumps(other).encode(), rig="sizes").json()
    diff = served["client"].get(
        f"/api/versions/{a['id']}/diff/{b['id']}", headers=served["roles"]["support"]
    )
    assert diff.status_code == 200, diff.text
    assert any("1292x964" in w and "640x480" in w for w in diff.json()["warnings"])
    same = served["client"].get(
        f"/api/versions/{a['id']}/diff/{a['id']}", headers=served["roles"]["support"]
    )
    assert not any("image" in w for w in same.json()["warnings"])


def test_the_cli_import_takes_the_verge_position(cli: Cli, tmp_path: Path) -> None:
    source = tmp_path / "a.json"
    source.write_text(json.dumps(_no_k3()))
    first = cli.json("import", str(source), "--verge-steps", "4")
    assert first["verge_steps"] == 4
    out = tmp_path / "exp.yaml"
    cli.ok("export", str(first["id"]), "--format", "opencv", "--out", str(out))
    again = cli.json("import", str(out), "--verge-steps", "4")
    assert again["verge_steps"] == 4 and again["same_as"] == [first["id"]]
    exported = tmp_path / "exp.json"
    cli.ok("export", str(first["id"]), "--format", "json", "--out", str(exported))
    assert json.loads(exported.read_text())["verge_steps"] == 4
    assert "says 4 but verge position 5" in cli.fails("import", str(exported), "--verge-steps", "5")
