"""Real processes on one SQLite store: concurrent writers lose nothing, SIGKILL leaves no trace."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from sqlalchemy import func, select

from calib_store import backup, versions
from calib_store.db import open_store
from calib_store.models import Activation, Blob, Dataset, Version
from tests.calib_store.store_docs import stereo_doc

REPO = Path(__file__).resolve().parents[2]

WRITER = """
import json, sys
from calib_store import versions
from calib_store.db import open_store
store = open_store(sys.argv[1])
doc = json.loads(sys.argv[2])
for i in range(int(sys.argv[3])):
    with store.transaction() as session:
        v = versions.save_version(session, "tank", "stereo", "air", doc, created_by=sys.argv[4])
        versions.activate(session, v, by=sys.argv[4], approve=True)
"""

KILLED = """
import json, sys
from calib_store import blobs, versions
from calib_store.db import open_store
store = open_store(sys.argv[1])
with store.transaction() as session:
    files = {f"{i:02d}.png": bytes([i]) * 200_000 for i in range(5)}
    dataset = blobs.put_dataset(session, store.blobs_dir, files)
    versions.save_version(session, "tank", "stereo", "air", json.loads(sys.argv[2]),
                          dataset=dataset, created_by="killed")
    print("flushed", flush=True)
    sys.stdin.read()  # hold the transaction open until killed
"""


def _python(code: str, *args: str) -> list[str]:
    return [sys.executable, "-c", textwrap.dedent(code), *args]


@pytest.mark.slow
def test_concurrent_writers_lose_nothing_and_keep_one_active(tmp_path: Path) -> None:
    open_store(tmp_path).close()
    doc, count, writers = json.dumps(stereo_doc()), 15, 4
    procs = [
        subprocess.Popen(
            _python(WRITER, str(tmp_path), doc, str(count), f"w{k}"),
            cwd=REPO,
            stderr=subprocess.PIPE,
            text=True,
        )
        for k in range(writers)
    ]
    for proc in procs:
        _, err = proc.communicate()
        assert proc.returncode == 0, err
    store = open_store(tmp_path)
    with store.sessions() as session:
        assert session.scalar(select(func.count()).select_from(Version)) == count * writers
        assert len(versions.list_versions(session, state="active")) == 1
        chain = list(session.scalars(select(Activation).order_by(Activation.id)))
        assert len(chain) == count * writers
        # each activation retired exactly the version the one before it activated
        assert [a.previous_id for a in chain[1:]] == [a.version_id for a in chain[:-1]]
        assert chain[0].previous_id is None
        assert {a.by for a in chain} == {f"w{k}" for k in range(writers)}
    assert backup.integrity(store).ok
    store.close()


def test_sigkill_in_the_middle_of_a_save_leaves_the_store_as_before(tmp_path: Path) -> None:
    store = open_store(tmp_path)
    with store.transaction() as session:
        versions.save_version(session, "tank", "stereo", "air", stereo_doc(), created_by="ann")
    proc = subprocess.Popen(
        _python(KILLED, str(tmp_path), json.dumps(stereo_doc())),
        cwd=REPO,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None and proc.stdout.readline().strip() == "flushed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    with store.sessions() as session:
        assert [v.created_by for v in versions.list_versions(session)] == ["ann"]
        for model in (Dataset, Blob):
            assert session.scalar(select(func.count()).select_from(model)) == 0
    with store.transaction() as session:  # the killed writer's lock is gone
        versions.save_version(session, "tank", "stereo", "air", stereo_doc(), created_by="bob")
    report = backup.integrity(store)
    assert report.ok and report.versions == 2, report.problems
    store.close()
