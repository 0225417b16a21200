"""Real processes on one store, SQLite and PostgreSQL: concurrent writers lose nothing, SIGKILL
in the middle of a save leaves the store as it was before that save.

The children are this module run as a program (``python -m tests.calib_store.test_store_processes
ROLE DATA_DIR URL ...``, an empty URL for SQLite); blobs are in ``tmp_path`` either way.
"""

from __future__ import annotations

import itertools
import json
import os
import selectors
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from sqlalchemy import func, select

from calib_store import backup, blobs, telemetry, versions
from calib_store.db import Store, open_store
from calib_store.models import (
    Activation,
    AuditEntry,
    Blob,
    Dataset,
    DatasetBlob,
    Rig,
    TelemetrySample,
    Version,
)
from tests.calib_store.store_docs import stereo_doc

REPO = Path(__file__).resolve().parents[2]
CHILD = "tests.calib_store.test_store_processes"

SOURCE = "canister"
SHARED = "shared_c"
"""The channel every telemetry writer writes to (each also has its own, ``own_<k>``)."""


@dataclass(frozen=True)
class Target:
    """Where the processes meet: the data directory (blobs) and the database URL ("" = SQLite)."""

    data_dir: Path
    url: str

    def open(self) -> Store:
        return open_store(self.data_dir, url=self.url or None)

    def spawn(self, role: str, *args: object, stdin: bool = False) -> subprocess.Popen[str]:
        """Start this module as ``role`` on the target; stdout and stderr are pipes."""
        argv = [sys.executable, "-m", CHILD, role, str(self.data_dir), self.url]
        return subprocess.Popen(
            [*argv, *map(str, args)],
            cwd=REPO,
            stdin=subprocess.PIPE if stdin else subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )


@pytest.fixture(params=["sqlite", "postgresql"])
def target(request: pytest.FixtureRequest, tmp_path: Path) -> Target:
    """A migrated, empty store on SQLite, then on PostgreSQL."""
    url = request.getfixturevalue("postgres_url") if request.param == "postgresql" else ""
    found = Target(tmp_path / "var", url)
    found.open().close()
    return found


@pytest.fixture
def opened(target: Target) -> Iterator[Store]:
    store = target.open()
    yield store
    store.close()


def _finish(proc: subprocess.Popen[str]) -> str:
    """Wait for a child; it must exit 0 with nothing on stderr. Returns its stdout."""
    out, err = proc.communicate()
    assert proc.returncode == 0 and err == "", err
    return out


def _count(store: Store, model: type) -> int:
    with store.sessions() as session:
        return session.scalar(select(func.count()).select_from(model)) or 0


# --- versions --------------------------------------------------------------------------------


def child_activations(store: Store, rig: str, count: str, user: str) -> None:
    """Save and activate ``count`` versions of (rig, stereo, air), one transaction each.

    Prints "begin" before each transaction.
    """
    for _ in range(int(count)):
        print("begin", flush=True)
        with store.transaction() as session:
            v = versions.save_version(session, rig, "stereo", "air", stereo_doc(), created_by=user)
            versions.activate(session, v, by=user, approve=True)


def child_hold_new_rig(store: Store, rig: str) -> None:
    """Save a version of a new rig, print "saved", commit when stdin closes."""
    with store.transaction() as session:
        versions.save_version(session, rig, "stereo", "air", stereo_doc(), created_by="first")
        print("saved", flush=True)
        sys.stdin.read()


def _wait_for_a_lock_wait(store: Store, proc: subprocess.Popen[str] | None = None) -> None:
    """On PostgreSQL, wait until a session of this database waits for a lock, or until ``proc``
    has exited (bounded)."""
    query = (
        "SELECT count(*) FROM pg_stat_activity "
        "WHERE datname = current_database() AND wait_event_type = 'Lock'"
    )
    for _ in range(4000):
        with store.engine.connect() as connection:
            if connection.exec_driver_sql(query).scalar():
                return
        if proc is not None and proc.poll() is not None:
            return
        time.sleep(0.005)
    raise AssertionError("the second writer never waited for the first")


def test_two_processes_creating_one_rig_both_save(target: Target, opened: Store) -> None:
    first = target.spawn("hold_new_rig", "reef", stdin=True)
    assert first.stdout is not None and first.stdout.readline().strip() == "saved"
    second = target.spawn("activations", "reef", 1, "second")
    assert second.stdout is not None and second.stdout.readline().strip() == "begin"
    if target.url:  # it waits on the rig's unique name (SQLite: on the write lock)
        _wait_for_a_lock_wait(opened)
    _finish(first)  # closes its stdin: the first commits the rig, then the second goes on
    _finish(second)
    with opened.sessions() as session:
        assert list(session.scalars(select(Rig.name))) == ["reef"]
        made = sorted((v.created_by, v.state) for v in versions.list_versions(session))
        assert made == [("first", "draft"), ("second", "active")]
        added = select(func.count()).where(AuditEntry.action == "rig.add")
        assert session.scalar(added) == 1


@pytest.mark.slow
def test_concurrent_writers_lose_nothing_and_keep_one_active(target: Target) -> None:
    count, writers = 15, 4
    procs = [target.spawn("activations", "tank", count, f"w{k}") for k in range(writers)]
    for proc in procs:
        _finish(proc)
    store = target.open()
    with store.sessions() as session:
        assert session.scalar(select(func.count()).select_from(Version)) == count * writers
        assert len(versions.list_versions(session, state="active")) == 1
        chain = list(session.scalars(select(Activation).order_by(Activation.id)))
        assert len(chain) == count * writers
        # each activation retired exactly the version the one before it activated
        assert [a.previous_id for a in chain[1:]] == [a.version_id for a in chain[:-1]]
        assert chain[0].previous_id is None
        assert {a.by for a in chain} == {f"w{k}" for k in range(writers)}
        active = versions.active_version(session, "tank", "stereo", "air")
        assert active is not None and active.id == chain[-1].version_id
    assert backup.integrity(store).ok
    store.close()


def child_version_killed(store: Store) -> None:
    """Store a dataset and a version, say so, then hold the transaction open until killed."""
    with store.transaction() as session:
        files = {f"{i:02d}.png": bytes([i]) * 200_000 for i in range(5)}
        dataset = blobs.put_dataset(session, store.blobs_dir, files)
        versions.save_version(
            session, "tank", "stereo", "air", stereo_doc(), dataset=dataset, created_by="killed"
        )
        print("flushed", flush=True)
        sys.stdin.read()


def test_sigkill_in_the_middle_of_a_save_leaves_the_store_as_before(
    target: Target, opened: Store
) -> None:
    with opened.transaction() as session:
        versions.save_version(session, "tank", "stereo", "air", stereo_doc(), created_by="ann")
    proc = target.spawn("version_killed", stdin=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "flushed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    with opened.sessions() as session:
        assert [v.created_by for v in versions.list_versions(session)] == ["ann"]
    assert [_count(opened, model) for model in (Dataset, DatasetBlob, Blob)] == [0, 0, 0]
    with opened.transaction() as session:  # the killed writer's locks are gone
        v = versions.save_version(session, "tank", "stereo", "air", stereo_doc(), created_by="bob")
        versions.activate(session, v, by="bob", approve=True)
    report = backup.integrity(opened)
    assert report.ok and report.versions == 2, report.problems


# --- telemetry -------------------------------------------------------------------------------


def telemetry_batch(writer: int, batch: int, size: int) -> list[tuple[float, str, str, float]]:
    """Writer ``writer``'s batch ``batch``: alternately its own channel and the shared one.

    Times are unique per writer (``writer * 1e6 + n``) and values small integers, so the sums
    per channel are exact.
    """
    rows = []
    for i in range(size):
        n = batch * size + i
        channel = SHARED if i % 2 else f"own_{writer}"
        rows.append((writer * 1e6 + n, SOURCE, channel, float(n % 97)))
    return rows


def child_telemetry_writer(store: Store, writer: str, batches: str, size: str) -> None:
    """Write ``batches`` batches of ``size`` samples, one ``write_samples`` call each."""
    for batch in range(int(batches)):
        rows = telemetry_batch(int(writer), batch, int(size))
        assert telemetry.write_samples(store, rows) == len(rows)


def child_telemetry_reader(store: Store, channels: str) -> None:
    """Count the channels' samples through chart queries: once, then "ready", then until stdin
    closes, then once more; print the states it saw, in order (a state: one count per channel).
    """
    names = channels.split(",")

    def counts() -> list[int]:
        return [
            int(telemetry.query(store, SOURCE, c, 0.0, 1e7, max_points=50).count.sum())
            for c in names
        ]

    stdin = selectors.DefaultSelector()
    stdin.register(sys.stdin, selectors.EVENT_READ)
    states = [counts()]
    print("ready", flush=True)
    while not stdin.select(timeout=0.005):  # a pause between queries: the writers need the CPU
        if (now := counts()) != states[-1]:
            states.append(now)
    sys.stdin.read()
    states.append(counts())
    print(json.dumps(states))


@pytest.mark.slow
def test_telemetry_writers_and_a_reader_at_once_every_sample_arrives_once(
    target: Target, opened: Store
) -> None:
    writers, batches, size = 4, 20, 200
    own = [f"own_{k}" for k in range(writers)]
    reader = target.spawn("telemetry_reader", ",".join([*own, SHARED]), stdin=True)
    assert reader.stdout is not None and reader.stdout.readline().strip() == "ready"
    procs = [target.spawn("telemetry_writer", k, batches, size) for k in range(writers)]
    for proc in procs:
        _finish(proc)
    states = json.loads(_finish(reader))  # closes its stdin first

    expected: dict[str, tuple[int, float]] = {}
    for k in range(writers):
        for b in range(batches):
            for _, _, channel, value in telemetry_batch(k, b, size):
                n, total = expected.get(channel, (0, 0.0))
                expected[channel] = (n + 1, total + value)
    # it read before the first write and after the last; counts only grew, by whole batches
    assert states[0] == [0] * len(expected)
    assert states[-1] == [expected[c][0] for c in [*own, SHARED]]
    for before, after in itertools.pairwise(states):
        assert all(a >= b for a, b in zip(after, before, strict=True)), (before, after)
    assert all(n % (size // 2) == 0 for state in states for n in state)

    sample = TelemetrySample
    statement = (
        select(
            sample.channel,
            func.count(),
            func.count(func.distinct(sample.time)),
            func.sum(sample.value),
        )
        .where(sample.source == SOURCE)
        .group_by(sample.channel)
    )
    with opened.sessions() as session:
        rows = {c: (n, distinct, total) for c, n, distinct, total in session.execute(statement)}
    assert rows == {c: (n, n, total) for c, (n, total) in expected.items()}
    assert sum(n for n, _ in expected.values()) == writers * batches * size


# --- blobs -----------------------------------------------------------------------------------

BLOB_BYTES = 16 << 20
"""Size of each file the killed blob writer stores (large: it is killed while writing one)."""

BLOB_FILES = 3


def _partial_tmp(blobs_dir: Path) -> Path | None:
    """A temporary blob file that holds some bytes but not all yet, if there is one."""
    for path in blobs_dir.glob("*/.tmp-*"):
        try:
            size = path.stat().st_size
        except FileNotFoundError:
            continue
        if 0 < size < BLOB_BYTES // 2:
            return path
    return None


def child_blobs_killed(store: Store, sources: str) -> None:
    """``put_dataset`` of the files in ``sources``; freeze itself in the middle of a blob write.

    A watcher thread waits until one blob is complete and the next one's temporary file is
    partly written, prints its path and stops the process (SIGSTOP) so the parent can look at
    that moment and kill it. If every write finished first (it should not), it prints "done".
    """
    done = threading.Event()
    before = set(blobs.blob_files(store.blobs_dir))

    def watch() -> None:
        while not done.is_set():
            partial = _partial_tmp(store.blobs_dir)
            if partial is not None and set(blobs.blob_files(store.blobs_dir)) - before:
                print(f"partial {partial}", flush=True)
                os.kill(os.getpid(), signal.SIGSTOP)
                return
            time.sleep(0.0005)
        print("done", flush=True)

    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    with store.transaction() as session:
        blobs.put_dataset(session, store.blobs_dir, sorted(Path(sources).iterdir()))
        done.set()
        watcher.join()
        sys.stdin.read()  # never commits


def _files(blobs_dir: Path) -> set[Path]:
    """Every file under the blobs folder, temporary ones included."""
    return {p for p in blobs_dir.rglob("*") if p.is_file()}


@pytest.mark.slow
def test_sigkill_while_blobs_are_written_leaves_no_row_and_gc_removes_the_files(
    target: Target, opened: Store, tmp_path: Path
) -> None:
    with opened.transaction() as session:
        kept = blobs.put_dataset(session, opened.blobs_dir, {"old.txt": b"kept"})
        kept_files = blobs.manifest(kept)
    sources = tmp_path / "images"
    sources.mkdir()
    for i in range(BLOB_FILES):
        (sources / f"{i:02d}.raw").write_bytes(bytes([i + 1]) * BLOB_BYTES)
    rows_before = [_count(opened, model) for model in (Dataset, DatasetBlob, Blob)]
    files_before = _files(opened.blobs_dir)

    proc = target.spawn("blobs_killed", sources, stdin=True)
    assert proc.stdout is not None
    line = proc.stdout.readline().split()
    assert line[0] == "partial", "the writer finished before it could be stopped"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL

    partial = Path(line[1])
    assert partial.is_file() and partial.stat().st_size < BLOB_BYTES  # left half written
    assert [_count(opened, model) for model in (Dataset, DatasetBlob, Blob)] == rows_before
    left = _files(opened.blobs_dir) - files_before
    finished = {p for p in left if not p.name.startswith(".")}
    assert finished and partial in left
    with opened.sessions() as session:
        listed = set(session.scalars(select(Blob.sha256)))
    for path in finished:  # complete under its name, but no row lists it
        name = path.parent.name + path.name
        assert blobs.sha256_of(path) == name and name not in listed
    report = backup.integrity(opened)
    assert report.ok, report.problems

    with opened.transaction() as session:  # young files: a save may still be in progress
        assert blobs.gc(session, opened.blobs_dir).orphan_files == ()
    assert _files(opened.blobs_dir) == files_before | left
    old = time.time() - 2 * blobs.GC_GRACE_S
    for path in _files(opened.blobs_dir):
        os.utime(path, (old, old))
    with opened.transaction() as session:
        report_gc = blobs.gc(session, opened.blobs_dir)
    assert report_gc.blobs == () and len(report_gc.orphan_files) == len(left)
    assert _files(opened.blobs_dir) == files_before

    # a torn file under a blob's own name (what a non-atomic writer leaves) is not trusted
    first = sorted(sources.iterdir())[0]
    torn = blobs.blob_path(opened.blobs_dir, blobs.sha256_of(first))
    torn.parent.mkdir(exist_ok=True)
    torn.write_bytes(first.read_bytes()[: BLOB_BYTES // 3])
    with opened.transaction() as session:
        dataset = blobs.put_dataset(session, opened.blobs_dir, sorted(sources.iterdir()))
        stored = blobs.manifest(dataset)
    for source in sources.iterdir():
        path = blobs.blob_path(opened.blobs_dir, stored[source.name])
        assert blobs.sha256_of(path) == blobs.sha256_of(source) == stored[source.name]
        assert path.stat().st_size == BLOB_BYTES
    assert not list(opened.blobs_dir.glob("*/.tmp-*"))
    report = backup.integrity(opened)
    assert report.ok and report.blobs == len(kept_files) + BLOB_FILES, report.problems


def child_hold_put(store: Store, text: str) -> None:
    """``put_dataset`` of one file holding ``text``, print "held", commit when stdin closes."""
    with store.transaction() as session:
        blobs.put_dataset(session, store.blobs_dir, {"x.txt": text.encode()})
        print("held", flush=True)
        sys.stdin.read()


def child_gc(store: Store) -> None:
    """``gc`` with its grace period; print what it removed."""
    with store.transaction() as session:
        report = blobs.gc(session, store.blobs_dir)
    print(json.dumps({"blobs": report.blobs, "orphan_files": report.orphan_files}))


def test_gc_while_a_save_reuses_a_stray_file_keeps_the_file(target: Target, opened: Store) -> None:
    # a file a killed save left two hours ago: no row, older than gc's grace period
    content = b"stray but complete"
    sha = blobs.sha256_of(content)
    stray = blobs.blob_path(opened.blobs_dir, sha)
    blobs.write_blob_file(stray, content, sha)
    old = time.time() - 2 * blobs.GC_GRACE_S
    os.utime(stray, (old, old))

    saver = target.spawn("hold_put", content.decode(), stdin=True)  # finds the file, adds a row
    assert saver.stdout is not None and saver.stdout.readline().strip() == "held"
    collector = target.spawn("gc")
    if target.url:  # PostgreSQL: gc must wait for the save (SQLite: the write lock does it)
        _wait_for_a_lock_wait(opened, collector)
    _finish(saver)
    assert json.loads(_finish(collector)) == {"blobs": [], "orphan_files": []}
    assert stray.is_file() and blobs.sha256_of(stray) == sha
    report = backup.integrity(opened)
    assert report.ok and report.blobs == 1, report.problems


# --- the children's entry point --------------------------------------------------------------

CHILDREN: dict[str, Callable[..., None]] = {
    "activations": child_activations,
    "hold_new_rig": child_hold_new_rig,
    "version_killed": child_version_killed,
    "telemetry_writer": child_telemetry_writer,
    "telemetry_reader": child_telemetry_reader,
    "blobs_killed": child_blobs_killed,
    "hold_put": child_hold_put,
    "gc": child_gc,
}


def main(argv: list[str]) -> None:
    """``ROLE DATA_DIR URL ARGS...``: open the store (migrated by the parent) and run ``ROLE``."""
    role, data_dir, url, *args = argv
    store = open_store(data_dir, url=url or None, migrate=False)
    try:
        CHILDREN[role](store, *args)
    finally:
        store.close()


if __name__ == "__main__":
    main(sys.argv[1:])
