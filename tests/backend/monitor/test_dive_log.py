"""The dive log on a real store: one dive at a time, found again after a restart, the active
calibrations at its start, events, refusals, the CSV export."""

from __future__ import annotations

import csv
import datetime
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from backend.monitor.dives import DiveConflictError, DiveLog, DiveNotFoundError
from backend.monitor.hub import Hub
from backend.monitor.recorder import last_sample_s
from calib_store import telemetry, versions
from calib_store.db import Store, open_store
from tests.backend.rig.docs import stereo_at


@pytest.fixture
def store(tmp_path: Path) -> Iterator[Store]:
    opened = open_store(tmp_path)
    yield opened
    opened.close()


def dive_log(store: Store, tmp_path: Path) -> DiveLog:
    log = DiveLog(store, Hub(), rig="tank", export_dir=tmp_path / "exports")
    log.load()
    return log


def test_a_dive_records_the_calibrations_active_at_its_start(store: Store, tmp_path: Path) -> None:
    with store.transaction() as session:
        version = versions.save_version(
            session, "tank", "stereo", "water", stereo_at(0, {1.0: 0.5}), created_by="test"
        )
        versions.approve(session, version, by="test")
        versions.activate(session, version, by="test")
    log = dive_log(store, tmp_path)
    dive = log.start(by="olga", notes="harbour")
    assert dive.calibration_version_id == version.id and dive.rig == "tank"
    (first,) = log.events(dive.id)
    assert (first.kind, first.by) == ("calibration", "system")
    assert first.text == f"water: active calibrations stereo #{version.id}"
    log.stop(dive.id, by="olga")
    air = dive_log(store, tmp_path)
    in_air = air.start(by="olga", medium="air")
    assert in_air.calibration_version_id is None
    assert air.events(in_air.id)[0].text == "air: active calibrations none"


def test_one_dive_at_a_time_and_the_running_one_is_found_after_a_restart(
    store: Store, tmp_path: Path
) -> None:
    log = dive_log(store, tmp_path)
    dive = log.start(by="olga")
    with pytest.raises(DiveConflictError, match="is running"):
        log.start(by="olga")
    again = dive_log(store, tmp_path)  # the service restarted mid-dive
    assert again.current_id == dive.id
    again.log_current("gap", "telemetry stopped")
    stopped = again.stop(dive.id, by="olga")
    assert stopped.ended_at is not None and again.current_id is None
    with pytest.raises(DiveConflictError, match="ended"):
        again.stop(dive.id, by="olga")
    again.log_current("gap", "no dive: nothing logged")
    late = again.add_event(dive.id, "note", "pipe was 2 m long", by="olga")  # the debrief
    assert [e.kind for e in again.events(dive.id)] == ["calibration", "gap", "post_dive_note"]
    assert late.by == "olga" and stopped.ended_at is not None and late.at >= stopped.ended_at
    with pytest.raises(DiveConflictError, match=f"dive {dive.id} ended at .*not a sighting"):
        again.add_event(dive.id, "sighting", "a seal at 14:02", by="olga")
    assert [d.id for d in again.recent()] == [dive.id]
    with pytest.raises(DiveNotFoundError):
        again.get(999)
    with pytest.raises(DiveNotFoundError):
        again.add_event(999, "note", "x", by="olga")
    with pytest.raises(ValueError, match="event kind"):
        again.add_event(dive.id, "Bad Kind", "x", by="olga")


def test_the_csv_export_has_the_dive_its_samples_and_events_only(
    store: Store, tmp_path: Path
) -> None:
    log = dive_log(store, tmp_path)
    before = time.time() - 60.0
    dive = log.start(by="olga")
    t0 = dive.started_at.timestamp()
    telemetry.write_samples(
        store,
        [(before, "canister", "cpu_c", 1.0), (t0 + 0.1, "canister", "cpu_c", 41.5),
         (t0 + 0.2, "canister", "rh_pct", 35.0)],
    )  # fmt: skip
    time.sleep(0.3)  # the note after the samples, the export after the note
    log.add_event(dive.id, "note", "pipe, 2 m", by="olga")
    path = log.export_csv(dive.id)
    rows = list(csv.DictReader(path.open()))
    assert [(r["record"], r["channel"] or r["kind"]) for r in rows] == [
        ("dive", "dive_start"),  # which dive (running: no dive_end yet)
        ("event", "calibration"),
        ("sample", "cpu_c"),
        ("sample", "rh_pct"),
        ("event", "note"),
    ]
    assert rows[0]["by"] == "olga" and rows[0]["text"].startswith(f"dive {dive.id} on rig ")
    assert rows[2]["value"] == "41.5"
    other = log.export_csv(dive.id)
    assert other != path and other.parent == tmp_path / "exports"  # one file per export


def test_a_crash_mid_dive_is_logged_at_the_next_start_from_the_last_sample(
    store: Store, tmp_path: Path
) -> None:
    log = dive_log(store, tmp_path)
    dive = log.start(by="olga")
    t_last = dive.started_at.timestamp() + 5.0
    telemetry.write_samples(store, [(t_last - 1.0, "canister", "cpu_c", 40.0),
                                    (t_last, "canister", "supply_v", 12.4)])  # fmt: skip
    again = dive_log(store, tmp_path)  # no "service stopped": it crashed
    since = dive.started_at.timestamp()
    assert last_sample_s(store, since_s=since) == t_last
    assert last_sample_s(store, since_s=t_last + 1.0) is None
    now = datetime.datetime.fromtimestamp(t_last + 42.0, datetime.UTC)
    again.log_restart(last_sample_s=t_last, now=now)
    restart = again.events(dive.id)[-1]
    assert (restart.kind, restart.by, restart.at) == ("service_restart", "system", now)
    last = datetime.datetime.fromtimestamp(t_last, datetime.UTC).strftime("%H:%M:%S.%f")[:-5]
    assert restart.text.startswith(f"service restarted: no telemetry from {now:%Y-%m-%d}T{last}Z")
    assert restart.text.endswith(" (42 s)")
    again.stop(dive.id, by="olga")
    again.log_restart(last_sample_s=None, now=now)  # no dive running: nothing
    assert again.events(dive.id)[-1].kind == "service_restart"
