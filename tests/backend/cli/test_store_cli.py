"""``vergecal store``: the whole life of a calibration through the CLI with --json, and errors.

The story tests run on SQLite and again with ``VERGECAL_DATABASE_URL`` set to a fresh PostgreSQL
database (``any_cli``; skipped without a server, see ``tests/calib_store/pg_server.py``).
"""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
from pathlib import Path
from typing import Any

import cv2
import pytest

from backend.cli.main import main
from calib_store import backup, versions
from calib_store.db import open_store
from tests.backend.cli.store_cli import DATABASE_URL, Cli
from tests.calib_store.pg_server import postgres_base, postgres_url  # noqa: F401 (fixtures)
from tests.calib_store.store_docs import stereo_doc


@pytest.fixture(params=["sqlite", "postgresql"])
def any_cli(request: pytest.FixtureRequest, cli: Cli, monkeypatch: pytest.MonkeyPatch) -> Cli:
    """``cli`` on SQLite, then with ``VERGECAL_DATABASE_URL`` a fresh PostgreSQL database."""
    if request.param == "postgresql":
        monkeypatch.setenv(DATABASE_URL, request.getfixturevalue("postgres_url"))
    return cli


def _doc_file(folder: Path, name: str, **changes: Any) -> Path:
    path = folder / name
    path.write_text(json.dumps(stereo_doc(**changes)), encoding="utf-8")
    return path


def test_import_list_activate_diff_rollback_lineage(any_cli: Cli, tmp_path: Path) -> None:
    cli = any_cli
    first = cli.json("import", str(_doc_file(tmp_path, "a.json")), "--rig", "tank")
    assert {k: first[k] for k in ("id", "rig", "kind", "medium", "state", "parent")} == {
        "id": 1,
        "rig": "tank",
        "kind": "stereo",
        "medium": "air",
        "state": "draft",
        "parent": None,
    }
    second = cli.json(
        "import", str(_doc_file(tmp_path, "b.json", baseline_m=0.2929)), "--rig", "tank"
    )
    listed = cli.json("list")
    assert isinstance(listed, list) and [v["id"] for v in listed] == [1, 2]
    assert all("created_at" in v for v in listed)

    assert cli.json("activate", "1", "--by", "lab")["activation"]["previous"] is None
    activated = cli.json("activate", str(second["id"]), "--by", "lab")
    assert activated["version"]["state"] == "active"
    assert activated["activation"] == {
        **activated["activation"],
        "previous": 1,
        "by": "lab",
        "action": "activate",
    }
    assert cli.json("show", "1")["state"] == "retired"

    diff = cli.json("diff", "1", "2")
    baseline = next(c for c in diff["parameters"] if c["name"] == "baseline_mm")
    assert baseline["delta"] == pytest.approx(2.9)
    assert [r["percent"] for r in diff["range_changes"]] == pytest.approx([1.0, 1.0, 1.0])

    rolled = cli.json("rollback", "--rig", "tank", "--by", "lab")
    assert (rolled["version"]["id"], rolled["activation"]["previous"]) == (1, 2)
    assert [h["action"] for h in cli.json("history", "--rig", "tank")] == [
        "activate",
        "activate",
        "rollback",
    ]
    assert "nothing to roll back" in cli.fails("rollback", "--rig", "tank")
    assert [v["id"] for v in cli.json("lineage", "2")] == [2]


def test_export_each_format_and_import_back(any_cli: Cli, tmp_path: Path) -> None:
    cli = any_cli
    cli.json("import", str(_doc_file(tmp_path, "a.json", fx=1610.5)))
    for fmt in ("opencv", "ros", "kalibr", "json"):
        out = tmp_path / f"out-{fmt}"
        assert cli.json("export", "1", "--format", fmt, "--out", str(out))["format"] == fmt
        back = cli.json("import", str(out))
        shown = cli.json("show", str(back["id"]))
        assert shown["parameters"]["left"]["K"][0][0] == pytest.approx(1610.5)
        assert shown["parameters"]["T"] == pytest.approx([-0.29, 0.0, 0.0])
    assert cli.json("show", "5")["dataset"] is not None  # the imported file kept as a blob
    # a.json, then the opencv, ros (2 files), kalibr and json exports
    assert cli.json("integrity")["blobs"] == 6
    storage = cv2.FileStorage(str(tmp_path / "out-opencv"), cv2.FILE_STORAGE_READ)
    assert storage.getNode("M1").mat()[0, 0] == pytest.approx(1610.5)
    storage.release()


def test_backup_restore_and_integrity(cli: Cli, tmp_path: Path) -> None:
    cli.json("import", str(_doc_file(tmp_path, "a.json")))
    assert cli.json("backup", str(tmp_path / "bk"))["versions"] == 1
    assert cli.json("integrity")["ok"] is True
    assert "not empty" in cli.fails("restore", str(tmp_path / "bk"))
    restored = Cli(tmp_path / "fresh", cli.capsys)
    assert restored.json("restore", str(tmp_path / "bk"))["versions"] == 1
    assert [v["id"] for v in restored.json("list")] == [1]
    assert cli.json("restore", str(tmp_path / "bk"), "--force")["versions"] == 1
    assert "not empty" in cli.fails("backup", str(tmp_path / "bk"))


@pytest.mark.parametrize("any_cli", ["postgresql"], indirect=True)
def test_backup_and_restore_of_a_postgresql_store_are_refused(any_cli: Cli, tmp_path: Path) -> None:
    cli = any_cli
    cli.json("import", str(_doc_file(tmp_path, "a.json")))
    assert "use the database server's own tools" in cli.fails("backup", str(tmp_path / "bk"))
    assert not (tmp_path / "bk").exists()
    other = open_store(tmp_path / "sqlite")  # a real backup of a SQLite store
    with other.transaction() as session:
        versions.save_version(session, "reef", "stereo", "air", stereo_doc(), created_by="ann")
    backup.backup(other, tmp_path / "bk")
    other.close()
    for argv in (("restore", str(tmp_path / "bk")), ("restore", str(tmp_path / "bk"), "--force")):
        assert "use the database server's own tools" in cli.fails(*argv)
    assert not (cli.data_dir / "vergecal.db").exists()
    assert [(v["id"], v["rig"]) for v in cli.json("list")] == [(1, "default")]
    assert cli.json("integrity") == {"ok": True, "problems": [], "versions": 1, "blobs": 1}
    assert cli.json("gc")["blobs"] == []


def test_bad_input_is_one_line_exit_2_and_stores_nothing(any_cli: Cli, tmp_path: Path) -> None:
    cli = any_cli
    bad = tmp_path / "bad.json"
    bad.write_text('{"kind": "stereo", "medium": "air"', encoding="utf-8")
    cli.fails("import", str(bad))
    wrong = json.loads(json.dumps(stereo_doc()))
    wrong["R"] = [[2, 0, 0], [0, 1, 0], [0, 0, 1]]
    bad.write_text(json.dumps(wrong), encoding="utf-8")
    assert "R" in cli.fails("import", str(bad))
    cli.fails("import", str(tmp_path / "missing.json"))
    assert not cli.data_dir.exists()  # a refused import creates no store
    cli.json("import", str(_doc_file(tmp_path, "a.json")))
    assert "no calibration version 7" in cli.fails("show", "7")
    assert "no calibration version" in cli.fails("activate", "7")
    cli.fails("diff", "1", "2")
    out = tmp_path / "x.yml"
    cli.fails("export", "9", "--format", "opencv", "--out", str(out))
    assert not out.exists()
    cli.fails("restore", str(tmp_path / "nowhere"))
    cli.fails("list", "--kind", "mono")  # argparse: one line, exit 2 too
    assert [v["id"] for v in cli.json("list")] == [1]  # the refused ones took no id either


def test_data_dir_comes_from_the_environment(tmp_path: Path) -> None:
    data = tmp_path / "from-env"

    def store(*argv: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-m", "backend.cli.main", "store", *argv, "--json"],
            capture_output=True,
            text=True,
            env={"VERGECAL_DATA_DIR": str(data), "PATH": "/usr/bin:/bin"},
            cwd=Path(__file__).resolve().parents[3],
            check=False,
        )

    listed = store("list")
    assert listed.returncode == 2 and f"no store at {data}" in listed.stderr
    assert not data.exists()
    result = store("import", str(_doc_file(tmp_path, "a.json")))
    assert result.returncode == 0, result.stderr
    assert (data / "vergecal.db").is_file()
    assert [v["id"] for v in json.loads(store("list").stdout)] == [1]


def test_a_damaged_database_or_an_unwritable_path_is_one_line(cli: Cli, tmp_path: Path) -> None:
    cli.json("import", str(_doc_file(tmp_path, "a.json")))
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert "file" in cli.fails("export", "1", "--format", "json", "--out", str(blocker / "a.json"))
    cli.fails("backup", str(blocker / "bk"))
    (cli.data_dir / "vergecal.db").write_bytes(b"this is not a database" * 1000)
    for name in ("vergecal.db-wal", "vergecal.db-shm"):
        (cli.data_dir / name).unlink(missing_ok=True)
    assert "database error" in cli.fails("list")


def test_a_data_dir_without_a_store_is_refused_and_not_created(
    cli: Cli, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    deep = Cli(tmp_path / "nonexistent" / "deep" / "dir", capsys)
    for argv in (
        ("list",),
        ("show", "1"),
        ("diff", "1", "2"),
        ("activate", "1"),
        ("rollback",),
        ("history",),
        ("export", "1", "--format", "json", "--out", str(tmp_path / "x.json")),
        ("backup", str(tmp_path / "bk")),
        ("integrity",),
        ("gc",),
    ):
        assert f"no store at {deep.data_dir}" in deep.fails(*argv)
    assert "--data-dir: no such folder" in deep.fails("import", str(_doc_file(tmp_path, "a.json")))
    assert "--data-dir: no such folder" in deep.fails("restore", str(tmp_path / "bk"))
    assert not (tmp_path / "nonexistent").exists()
    assert not (tmp_path / "x.json").exists() and not (tmp_path / "bk").exists()
    empty = Cli(tmp_path / "empty", capsys)
    empty.data_dir.mkdir()
    assert "no store at" in empty.fails("list")
    assert list(empty.data_dir.iterdir()) == []


def test_outputs_in_a_missing_folder_are_refused(cli: Cli, tmp_path: Path) -> None:
    cli.json("import", str(_doc_file(tmp_path, "a.json")))
    missing = tmp_path / "nonexistent"
    for fmt in ("json", "ros"):
        err = cli.fails("export", "1", "--format", fmt, "--out", str(missing / "x"))
        assert f"--out: no such folder {missing}" in err
    assert f"no such folder {missing}" in cli.fails("backup", str(missing / "bk"))
    assert not missing.exists()


def test_exports_and_backups_follow_the_umask(cli: Cli, tmp_path: Path) -> None:
    cli.json("import", str(_doc_file(tmp_path, "a.json")))
    old = os.umask(0o027)
    try:
        cli.json("export", "1", "--format", "json", "--out", str(tmp_path / "a-out.json"))
        cli.json("export", "1", "--format", "ros", "--out", str(tmp_path / "ros"))
        cli.json("export", "1", "--format", "opencv", "--out", str(tmp_path / "ros" / "c.yml"))
        cli.json("backup", str(tmp_path / "bk"))
    finally:
        os.umask(old)

    def mode(path: Path) -> int:
        return stat.S_IMODE(path.stat().st_mode)

    assert mode(tmp_path / "a-out.json") == 0o640
    assert mode(tmp_path / "ros") == 0o750
    assert {mode(f) for f in (tmp_path / "ros").iterdir()} == {0o640}
    backup = tmp_path / "bk"
    assert mode(backup) == 0o750
    folders = [p for p in backup.rglob("*") if p.is_dir()]
    files = [p for p in backup.rglob("*") if p.is_file()]
    assert folders and {mode(p) for p in folders} == {0o750}
    assert len(files) >= 3 and {mode(p) for p in files} == {0o640}


def test_blank_user_names_are_refused(cli: Cli, tmp_path: Path) -> None:
    cli.json("import", str(_doc_file(tmp_path, "a.json")))
    for argv in (("activate", "1"), ("approve", "1"), ("retire", "1"), ("rollback",)):
        for blank in ("", "  "):
            assert "must not be blank" in cli.fails(*argv, "--by", blank)
    assert "must not be blank" in cli.fails("import", str(tmp_path / "a.json"), "--by", "")
    assert [(v["id"], v["state"]) for v in cli.json("list")] == [(1, "draft")]
    assert cli.json("history") == []


def test_data_dir_before_the_sub_command(
    cli: Cli, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cli.json("import", str(_doc_file(tmp_path, "a.json")))
    assert main(["store", "--data-dir", str(cli.data_dir), "list", "--json"]) == 0
    assert [v["id"] for v in json.loads(capsys.readouterr().out)] == [1]
    other = tmp_path / "other"  # the sub-command's own option wins
    assert main(["store", "--data-dir", str(other), "list", "--data-dir", str(cli.data_dir)]) == 0
    assert "stereo" in capsys.readouterr().out
    assert not other.exists()


def test_diff_warns_of_different_media_and_refractive_models(cli: Cli, tmp_path: Path) -> None:
    cli.json("import", str(_doc_file(tmp_path, "a.json")))
    cli.json("import", str(_doc_file(tmp_path, "w.json", medium="water")))
    refractive = stereo_doc()
    for side in ("left", "right"):
        refractive[side]["port"] = {
            "distance_m": 0.01,
            "thickness_m": 0.008,
            "n_glass": 1.49,
            "n_water": 1.333,
        }
    path = tmp_path / "r.json"
    refractive.update(model="refractive", medium="water")
    path.write_text(json.dumps(refractive), encoding="utf-8")
    cli.json("import", str(path))

    media = cli.json("diff", "1", "2")
    assert media["warnings"] == ["A is air, B is water: the range change compares different media"]
    code, out, _ = cli.run("diff", "1", "2")
    assert code == 0
    assert out.splitlines()[0] == (
        "warning: A is air, B is water: the range change compares different media"
    )
    assert cli.json("diff", "2", "3")["warnings"] == [
        "B is refractive: its K is the in-air one, the range model here ignores the port"
    ]
    assert len(cli.json("diff", "3", "1")["warnings"]) == 2
    assert cli.json("diff", "3", "3")["warnings"][0].startswith("A and B are refractive")
    assert cli.json("diff", "1", "1")["warnings"] == []
    assert cli.run("diff", "1", "1")[1].startswith("version 1 -> 1")


def test_show_prints_a_summary_and_json_the_whole_document(cli: Cli, tmp_path: Path) -> None:
    cli.json("import", str(_doc_file(tmp_path, "a.json", fx=1610.5)), "--notes", "tank test")
    code, out, _ = cli.run("show", "1")
    assert code == 0
    assert out.splitlines()[:2] == [
        "version 1: default stereo air draft (parent -)",
        f"created {cli.json('show', '1')['created_at']} by {cli.json('show', '1')['created_by']}",
    ]
    for text in (
        "image size 1292x964 px",
        "fx left 1610.5 px, right 1610.5 px",
        "baseline 290.00 mm",
        "RMS 0.2 px",
        "notes: tank test",
    ):
        assert text in out
    assert '"K"' not in out and len(out.splitlines()) < 12
    full = cli.json("show", "1")
    assert full["parameters"]["left"]["K"][0][0] == 1610.5 and full["lineage"] == [1]
