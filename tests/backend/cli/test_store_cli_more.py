"""``vergecal store``: what a new-user trial found (issue 4): restores that leave nothing behind,
imports that store the file's numbers, integrity and gc reports, delete, lineage on import,
export refusing to overwrite, list/show/diff texts, the help texts."""

from __future__ import annotations

import json
import os
import re
import sqlite3
from pathlib import Path
from typing import Any

import pytest

from backend.cli.main import main
from calib_store import blobs, versions
from calib_store.blobs import GC_GRACE_S
from calib_store.db import open_store
from tests.backend.calibration.test_curve import power_points
from tests.backend.calibration.test_verged import write_verged_model
from tests.backend.cli.store_cli import Cli
from tests.calib_store.store_docs import stereo_doc


def _write(path: Path, data: dict[str, Any]) -> Path:
    path.write_text(json.dumps(data), encoding="utf-8")
    return path


def _stereo(folder: Path, name: str = "a.json", **changes: Any) -> str:
    return str(_write(folder / name, stereo_doc(**changes)))


# 1. restore


def test_a_damaged_backup_restored_by_the_cli_leaves_no_store(cli: Cli, tmp_path: Path) -> None:
    cli.json("import", _stereo(tmp_path))
    cli.json("backup", str(tmp_path / "bk"))
    blob = next(blobs.blob_files(tmp_path / "bk" / "blobs"))
    good = blob.read_bytes()
    blob.write_bytes(b"altered")
    fresh = Cli(tmp_path / "new", cli.capsys)
    assert "does not match its content" in fresh.fails("restore", str(tmp_path / "bk"))
    assert not fresh.data_dir.exists()
    blob.write_bytes(good)
    assert fresh.json("restore", str(tmp_path / "bk"))["versions"] == 1
    assert "no such folder" in fresh.fails("restore", str(tmp_path / "nowhere"))


# 2. imports store the file's numbers


def test_a_verged_model_with_edited_or_missing_coefficients_is_refused(
    cli: Cli, tmp_path: Path
) -> None:
    path = write_verged_model(tmp_path / "m.json")
    data = json.loads(path.read_text(encoding="utf-8"))
    assert cli.json("import", str(path))["kind"] == "verged_model"  # as written: accepted
    edited = json.loads(json.dumps(data))
    edited["coefficients"]["yaw"][0] = 0.5
    err = cli.fails("import", str(_write(tmp_path / "e.json", edited)))
    assert "field 'coefficients.yaw' disagrees with the fit of 'calibrated' (0.5 vs " in err
    del edited["coefficients"]["yaw"]
    assert "field 'coefficients.yaw' is missing" in cli.fails(
        "import", str(_write(tmp_path / "e.json", edited))
    )
    del edited["coefficients"]
    assert "field 'coefficients' is missing" in cli.fails(
        "import", str(_write(tmp_path / "e.json", edited))
    )
    assert [v["id"] for v in cli.json("list")] == [1]


def test_a_curve_with_a_bad_field_names_it(cli: Cli, tmp_path: Path) -> None:
    from backend.calibration.curve import fit_curve

    curve = fit_curve(power_points([0.8, 1.2, 1.7, 2.3]), medium="water")
    data = json.loads(curve.to_json())
    data["b"] = "x"
    err = cli.fails("import", str(_write(tmp_path / "c.json", data)))
    assert "field 'b' must be a number, got 'x'" in err and "could not convert" not in err
    del data["b"]
    assert "field 'b' is missing" in cli.fails("import", str(_write(tmp_path / "c.json", data)))


# 3. integrity


def test_integrity_lists_every_problem_and_names_the_versions(cli: Cli, tmp_path: Path) -> None:
    cli.json("import", _stereo(tmp_path, "a.json"))
    cli.json("import", _stereo(tmp_path, "b.json", fx=1600.0))
    assert cli.ok("integrity") == "ok: 2 versions, 2 blobs\n"
    files = list(blobs.blob_files(cli.data_dir / "blobs"))
    files[0].unlink()
    files[1].write_bytes(b"edited")
    (cli.data_dir / "blobs" / "notes.txt").write_text("a file that is no blob")
    code, out, err = cli.run("integrity")
    lines = err.splitlines()
    assert (code, out) == (2, "")
    assert lines[0] == "vergecal: integrity check failed: 3 problems (2 versions, 2 blobs checked)"
    assert len(lines) == 4
    assert sum("is missing (dataset " in line for line in lines) == 1
    assert sum("does not match its content (dataset " in line for line in lines) == 1
    assert any(line.endswith("'a.json': version 1)") for line in lines)
    assert any(line.endswith("'b.json': version 2)") for line in lines)
    assert "blobs/notes.txt is not a blob" in err
    code, out, err = cli.run("integrity", "--json")
    report = json.loads(out)
    assert (code, err, report["ok"], len(report["problems"])) == (2, "", False, 3)
    assert (report["versions"], report["blobs"]) == (2, 2)


def test_integrity_grammar_for_one_problem(cli: Cli, tmp_path: Path) -> None:
    cli.json("import", _stereo(tmp_path))
    assert cli.ok("integrity") == "ok: 1 version, 1 blob\n"
    (cli.data_dir / "blobs" / "zz").mkdir()
    (cli.data_dir / "blobs" / "zz" / "junk").write_text("x")
    code, _, err = cli.run("integrity")
    assert code == 2 and err.splitlines()[0].endswith("1 problem (1 version, 1 blob checked)")
    assert "blobs/zz/junk is not a blob" in err


# 4. gc


def _age(path: Path, seconds: float) -> None:
    old = path.stat().st_mtime - seconds
    os.utime(path, (old, old))


def test_gc_counts_unused_blobs_and_orphan_files_apart(cli: Cli, tmp_path: Path) -> None:
    cli.json("import", _stereo(tmp_path))
    root = cli.data_dir / "blobs"
    stray = root / "ab" / ("c" * 62)
    stray.parent.mkdir()
    stray.write_bytes(b"abcd")
    junk = root / "junk.txt"
    junk.write_bytes(b"xyz")
    assert cli.ok("gc") == "removed 0 unused blobs and 0 orphan files, 0 bytes\n"  # too young
    for path in (stray, junk):
        _age(path, 2 * GC_GRACE_S)
    assert cli.ok("gc") == "removed 0 unused blobs and 2 orphan files, 7 bytes\n"
    assert not (root / "ab").exists()  # the empty fan-out folder went too
    assert cli.ok("integrity").startswith("ok: ")


# 5. no Python None in the texts


def test_activation_and_history_texts_say_none_and_a_clear_retire(cli: Cli, tmp_path: Path) -> None:
    cli.json("import", _stereo(tmp_path, "a.json"), "--rig", "tank")
    cli.json("import", _stereo(tmp_path, "b.json", fx=1600.0), "--rig", "tank")
    assert cli.ok("activate", "1", "--by", "lab").splitlines()[1] == (
        "activate: previous active version: none"
    )
    assert cli.ok("activate", "2", "--by", "lab").splitlines()[1] == (
        "activate: previous active version: 1"
    )
    cli.ok("retire", "2", "--by", "lab")
    history = cli.ok("history", "--rig", "tank")
    assert "None" not in history
    lines = [line.split("  ", 1)[1] for line in history.splitlines()]
    assert lines == [
        "activate version 1 by lab (previous active: none)",
        "activate version 2 by lab (previous active: 1)",
        "retire   version 2 retired by lab (no active version after it)",
    ]


# 6. delete a draft


def _audit(data_dir: Path, action: str) -> list[tuple[str, int | None]]:
    with sqlite3.connect(data_dir / "vergecal.db") as connection:
        rows = connection.execute(
            "SELECT who, before_id FROM audit_log WHERE action = ? ORDER BY id", (action,)
        ).fetchall()
    connection.close()
    return [(str(who), before) for who, before in rows]


def test_delete_a_draft_only_and_audit_it(cli: Cli, tmp_path: Path) -> None:
    cli.json("import", _stereo(tmp_path, "a.json"))
    cli.json("import", _stereo(tmp_path, "b.json", fx=1600.0))
    cli.json("import", _stereo(tmp_path, "c.json", fx=1590.0))
    store = open_store(cli.data_dir)
    with store.transaction() as session:
        versions.derive(session, 3, created_by="ann", notes="child")
    store.close()
    cli.ok("approve", "1", "--by", "lab")
    assert "version 1 is approved: only a draft can be deleted" in cli.fails("delete", "1")
    assert "version 3 has derived versions (4): it cannot be deleted" in cli.fails("delete", "3")
    assert "no calibration version 9" in cli.fails("delete", "9")
    out = cli.ok("delete", "2", "--by", "bob")
    assert out.startswith("deleted draft 2  default  stereo (chessboard)  air  draft")
    assert [v["id"] for v in cli.json("list")] == [1, 3, 4]
    assert _audit(cli.data_dir, "version.delete") == [("bob", 2)]
    assert cli.ok("gc").startswith("removed 1 unused blob and 0 orphan files, ")
    assert cli.ok("integrity").startswith("ok: 3 versions, 2 blobs")


# 7. import --parent, and the same document twice


def test_import_with_a_parent_and_a_note_for_the_same_document(cli: Cli, tmp_path: Path) -> None:
    cli.json("import", _stereo(tmp_path, "air.json"), "--rig", "tank")
    code, _, err = cli.run(
        "import", _stereo(tmp_path, "water.json", medium="water"), "--parent", "1"
    )
    assert (code, err) == (0, "")
    child = cli.json("show", "2")
    assert (child["parent"], child["rig"], child["lineage"]) == (1, "tank", [2, 1])
    code, _, err = cli.run("import", _stereo(tmp_path, "again.json"), "--rig", "tank")
    assert code == 0
    assert err == "vergecal: note: the same document as version 1 (stored again as version 3)\n"
    assert [v["id"] for v in cli.json("list")] == [1, 2, 3]
    assert "no calibration version 8" in cli.fails(
        "import", _stereo(tmp_path, "x.json"), "--parent", "8"
    )
    assert "belongs to rig 'tank'" in cli.fails(
        "import", _stereo(tmp_path, "x.json"), "--parent", "1", "--rig", "boat"
    )
    assert "a rig needs a non-empty name" in cli.fails(
        "import", _stereo(tmp_path, "x.json"), "--rig", ""
    )
    assert len(cli.json("list")) == 3


# 8. export does not overwrite silently


def test_export_refuses_an_existing_out_unless_forced(cli: Cli, tmp_path: Path) -> None:
    cli.json("import", _stereo(tmp_path))
    out = tmp_path / "out.json"
    out.write_text("the lab's file")
    assert f"--out: {out} exists: give --force to replace it" in cli.fails(
        "export", "1", "--format", "json", "--out", str(out)
    )
    assert out.read_text() == "the lab's file"
    cli.ok("export", "1", "--format", "json", "--out", str(out), "--force")
    assert json.loads(out.read_text())["kind"] == "stereo"
    folder = tmp_path / "ros"
    cli.ok("export", "1", "--format", "ros", "--out", str(folder))
    assert "left.yaml exists" in cli.fails("export", "1", "--format", "ros", "--out", str(folder))
    cli.ok("export", "1", "--format", "ros", "--out", str(folder), "--force")


# 9. the default rig


def test_a_missing_rig_names_the_rigs_there_are(cli: Cli, tmp_path: Path) -> None:
    cli.json("import", _stereo(tmp_path, "a.json"), "--rig", "tank")
    cli.json("import", _stereo(tmp_path, "b.json", fx=1600.0), "--rig", "boat")
    assert cli.fails("history").endswith(
        "no rig named 'default' (the store's rigs: boat, tank): give --rig NAME\n"
    )
    assert "the store's rigs: boat, tank" in cli.fails("rollback", "--rig", "reef")
    assert "the store's rigs: boat, tank" in cli.fails("list", "--rig", "reef")


# 10. list


def test_list_is_aligned_under_a_header_with_limit_and_since(cli: Cli, tmp_path: Path) -> None:
    cli.json("import", _stereo(tmp_path, "a.json"), "--rig", "tank", "--notes", "x" * 50)
    cli.json("import", _stereo(tmp_path, "b.json", fx=1600.0), "--rig", "reef-boat")
    cli.json("import", str(write_verged_model(tmp_path / "m.json")), "--rig", "tank")
    lines = cli.ok("list").splitlines()
    assert lines[0].split() == list(
        ("id", "rig", "kind", "medium", "verge", "state", "created", "by", "parent", "notes")
    )
    starts = [m.start() for m in re.finditer(r"\S+", lines[0])][1:]
    for line in lines[1:]:
        assert all(line[k - 1] == " " and line[k] != " " for k in starts if k < len(line)), line
    assert "x" * 27 + "..." in lines[1] and "x" * 28 not in lines[1]
    assert "stereo (chessboard)" in lines[1] and "verged_model" in lines[3]
    assert "-3..0" in lines[3]
    assert [v["id"] for v in cli.json("list", "--limit", "2")] == [2, 3]
    assert [line.split()[0] for line in cli.ok("list", "--limit", "1").splitlines()] == ["id", "3"]
    assert [v["id"] for v in cli.json("list", "--since", "2000-01-01")] == [1, 2, 3]
    assert cli.ok("list", "--since", "2999-01-01") == "no versions\n"
    assert "not a date" in cli.fails("list", "--since", "yesterday")
    assert "must be 1 or more" in cli.fails("list", "--limit", "0")


# 11. show, per kind


def test_show_gives_the_numbers_of_each_kind(cli: Cli, tmp_path: Path) -> None:
    from backend.calibration.curve import fit_curve

    doc = stereo_doc()
    doc.update(views_used=13, verge_steps=-2)
    cli.json("import", str(_write(tmp_path / "s.json", doc)))
    cli.json("import", str(write_verged_model(tmp_path / "m.json")))
    curve = fit_curve(power_points([0.8, 1.2, 1.7, 2.3]), medium="water", verge_steps=-2)
    (tmp_path / "c.json").write_text(curve.to_json(), encoding="utf-8")
    cli.json("import", str(tmp_path / "c.json"))
    stereo = cli.ok("show", "1")
    for text in (
        "method chessboard, verge position -2",
        "fx left 1625 px, right 1625 px",
        "baseline 290.00 mm",
        "RMS 0.2 px over 13 views used",
        "dataset 1, code version ",
    ):
        assert text in stereo
    verged = cli.ok("show", "2")
    assert "fitted on verge positions -3, -2, -1, 0 (valid from -3 to 0)" in verged
    assert "fit residual RMS: yaw " in verged and " deg, " in verged and " mm" in verged
    shown = cli.ok("show", "3")
    assert f"z = a d^b: a {curve.a:.6g}, b {curve.b:.6g}" in shown
    assert "RMSE " in shown and "% over 4 points used" in shown
    assert "valid in water at verge position -2 only" in shown
    assert "None" not in stereo + verged + shown


# 12. diff


def test_diff_text_puts_the_range_change_first_and_hides_rounding(cli: Cli, tmp_path: Path) -> None:
    cli.json("import", _stereo(tmp_path, "a.json"), "--rig", "tank")
    cli.json("import", _stereo(tmp_path, "b.json", fx=1630.0, rms_px=0.25), "--rig", "boat")
    lines = cli.ok("diff", "1", "2").splitlines()
    assert lines[0] == "warning: A is of rig 'tank', B of rig 'boat'"
    assert lines[1] == "version 1 -> 2 (A = 1 is the reference)"
    assert lines[2].startswith("range change (A read by B):")
    assert lines[3].startswith("  at 1 m: reads ")
    assert lines[6] == "parameters:"
    assert "  left.fx: 1625 -> 1630 px (delta 5 px)" in lines
    assert not any(line.startswith("  left.cx") for line in lines)  # unchanged: hidden
    assert "metrics:" in lines and "  rms_px: 0.2 -> 0.25 px (delta 0.05 px)" in lines
    assert lines[-1].startswith("(") and "unchanged" in lines[-1]
    same = cli.ok("diff", "1", "1")
    assert "R.relative_angle_deg" not in same and "parameters:" not in same
    full = cli.json("diff", "1", "1")
    assert any(c["name"] == "R.relative_angle_deg" for c in full["parameters"])  # JSON keeps all


# 13. help texts


def _help(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    with pytest.raises(SystemExit):
        main(["store", *argv, "--help"])
    return " ".join(capsys.readouterr().out.split())


def test_help_texts_describe_the_arguments(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("COLUMNS", "200")
    text = _help(capsys, "import")
    assert "path calibration file (stereo in opencv/kalibr YAML or JSON" in text
    assert "--parent ID the version this one derives from" in text
    assert "$VERGECAL_DATABASE_URL puts the database elsewhere" in text
    assert "--rig RIG rig name (default: default)" in _help(capsys, "history")
    assert "A the reference version's id" in _help(capsys, "diff")
    export = _help(capsys, "export")
    assert "id the id of the version to write" in export and "--force" in export
    assert "delete a draft that nothing derives from" in _help(capsys, "delete")
