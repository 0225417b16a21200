"""``vergecal store`` with the other kinds: verged models and distance curves imported, listed,
exported (json only), diffed; the method of stereo versions; every refusal one line, nothing stored.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from backend.calibration.curve import DistanceCurve, fit_curve
from backend.calibration.documents import document_from_dict, read_document
from backend.calibration.verged import VergedModel
from calib_store.formats import FormatError
from tests.backend.calibration.test_curve import power_points
from tests.backend.calibration.test_verged import write_verged_model
from tests.backend.cli.store_cli import Cli
from tests.calib_store.store_docs import stereo_doc


@pytest.fixture
def store(cli: Cli) -> Cli:
    return cli


def _curve_file(path: Path, *, a: float = 400.0, **recorded: Any) -> Path:
    curve = fit_curve(power_points([0.8, 1.2, 1.7, 2.3, 2.9], a=a), **recorded)
    path.write_text(curve.to_json(), encoding="utf-8")
    return path


def _write(path: Path, data: dict[str, Any]) -> Path:
    path.write_text(json.dumps(data), encoding="utf-8")
    return path


def test_a_verged_model_is_stored_shown_and_exported_as_json(store: Cli, tmp_path: Path) -> None:
    model_file = write_verged_model(tmp_path / "model.json")
    version = store.json("import", str(model_file), "--rig", "tank")
    assert {k: version[k] for k in ("kind", "medium", "verge_steps", "method", "state")} == {
        "kind": "verged_model",
        "medium": "air",
        "verge_steps": [-3, -2, -1, 0],
        "method": None,
        "state": "draft",
    }
    shown = store.json("show", str(version["id"]))
    original = VergedModel.from_json(model_file.read_text(encoding="utf-8"))
    assert shown["parameters"]["coefficients"] == original.to_dict()["coefficients"]
    out = tmp_path / "out.json"
    store.json("export", str(version["id"]), "--format", "json", "--out", str(out))
    back = VergedModel.from_json(out.read_text(encoding="utf-8"))
    assert back.to_dict() == original.to_dict()
    assert "json only" in store.fails("export", "1", "--format", "opencv", "--out", str(out))
    assert store.json("import", str(out))["verge_steps"] == [-3, -2, -1, 0]
    assert [v["kind"] for v in store.json("list", "--kind", "verged_model")] == ["verged_model"] * 2


def test_a_curve_records_its_medium_and_verge_position(store: Cli, tmp_path: Path) -> None:
    water = _curve_file(tmp_path / "water.json", medium="water", verge_steps=-2)
    version = store.json("import", str(water), "--rig", "tank")
    assert (version["kind"], version["medium"], version["verge_steps"]) == (
        "distance_curve",
        "water",
        -2,
    )
    assert "'water' but 'air' was asked for" in store.fails("import", str(water), "--medium", "air")
    unrecorded = _curve_file(tmp_path / "old.json", a=410.0)
    assert "give --medium air|water" in store.fails("import", str(unrecorded))
    second = store.json("import", str(unrecorded), "--medium", "water", "--rig", "tank")
    shown = store.json("show", str(second["id"]))
    assert DistanceCurve.from_dict(shown["parameters"]).medium == "water"
    assert shown["metrics"]["rmse_percent"] == pytest.approx(0.0, abs=1e-9)

    diff = store.json("diff", str(version["id"]), str(second["id"]))
    deltas = {c["name"]: c["delta"] for c in diff["parameters"]}
    assert deltas["a"] == pytest.approx(10.0) and deltas.get("b", 0.0) == pytest.approx(0, abs=1e-9)
    assert [r["percent"] for r in diff["range_changes"]] == pytest.approx([2.5, 2.5, 2.5])
    store.json("import", str(_write(tmp_path / "s.json", stereo_doc())), "--rig", "tank")
    assert "cannot compare a distance_curve" in store.fails("diff", "1", "3")


def test_stereo_versions_say_their_method_and_list_filters_on_it(
    store: Cli, tmp_path: Path
) -> None:
    maris = {**stereo_doc(medium="water"), "underwater": {"method": "maris", "dK1": 0.1}}
    store.json("import", str(_write(tmp_path / "a.json", stereo_doc())))
    store.json("import", str(_write(tmp_path / "b.json", maris)))
    assert [v["method"] for v in store.json("list")] == ["chessboard", "maris"]
    assert [v["id"] for v in store.json("list", "--method", "maris")] == [2]
    code, out, _ = store.run("list")
    assert code == 0 and out.splitlines()[2].split()[2:5] == ["stereo", "(maris)", "water"]
    store.fails("list", "--method", "magic")


@pytest.mark.parametrize(
    ("damage", "match"),
    [
        (lambda d: d.pop("calibrated"), "malformed verged model"),
        (lambda d: d.update(kind="verged_modle"), "field 'kind'"),
        (lambda d: d.update(medium="oil"), "medium"),
    ],
)
def test_a_bad_verged_model_stores_nothing(
    store: Cli, tmp_path: Path, damage: Any, match: str
) -> None:
    data = json.loads(write_verged_model(tmp_path / "m.json").read_text(encoding="utf-8"))
    damage(data)
    assert match in store.fails("import", str(_write(tmp_path / "bad.json", data)))
    assert not store.data_dir.exists()


def test_read_document_gives_the_normalised_document(tmp_path: Path) -> None:
    doc = read_document(_curve_file(tmp_path / "c.json", medium="air"))
    assert (doc.kind, doc.medium, doc.verge_steps) == ("distance_curve", "air", None)
    assert doc.parameters["medium"] == "air" and "points" in doc.parameters
    stereo = document_from_dict(stereo_doc(medium="water"))
    assert (stereo.kind, stereo.medium) == ("stereo", "water")
    assert stereo.parameters["kind"] == "stereo" and "rms_px" in stereo.metrics
    with pytest.raises(FormatError, match=r"curve\.json: malformed distance curve"):
        read_document(_write(tmp_path / "curve.json", {"kind": "distance_curve", "a": 1}))
    with pytest.raises(ValueError, match="JSON object"):
        document_from_dict([1, 2])
