"""Dives (with the calibration active at their start), events, alarms and their audit lines, the
CSV export of a dive; on SQLite and PostgreSQL."""

from __future__ import annotations

import csv
import datetime
from pathlib import Path

import pytest

from calib_store import audit, dives, telemetry, versions
from calib_store.db import Store, StoreError

START = datetime.datetime(2026, 3, 1, 9, 0, tzinfo=datetime.UTC)


def _activate(store: Store, medium: str) -> int:
    with store.transaction() as session:
        v = versions.save_version(session, "tank", "stereo", medium, {"x": 1}, created_by="ann")
        versions.activate(session, v, by="lab", approve=True)
        return v.id


def test_a_dive_records_the_active_stereo_version_of_its_medium(any_store: Store) -> None:
    _activate(any_store, "air")
    water = _activate(any_store, "water")
    with any_store.transaction() as session:
        dive = dives.start_dive(session, "tank", by="sam", notes="harbour", at=START)
        in_air = dives.start_dive(session, "tank", by="sam", medium="air")
        dive_id = dive.id
        assert in_air.calibration_version_id not in (None, water)
    _activate(any_store, "water")  # a later activation does not change the dive
    with any_store.sessions() as session:
        row = dives.get_dive(session, dive_id)
        assert row.calibration_version_id == water
        assert (row.rig.name, row.notes, row.started_at, row.ended_at) == (
            "tank",
            "harbour",
            START,
            None,
        )
        (line,) = [
            e for e in audit.entries(session, action_prefix="dive.") if e.after_id == dive_id
        ]
        assert (line.who, line.details["calibration_version"]) == ("sam", water)


def test_a_dive_without_an_active_calibration_and_its_end(any_store: Store) -> None:
    with any_store.transaction() as session:
        versions.get_rig(session, "tank", create=True)
        dive = dives.start_dive(session, "tank", by="sam", at=START)
        assert dive.calibration_version_id is None
        dives.end_dive(session, dive, by="sam", at=START + datetime.timedelta(hours=8))
        with pytest.raises(StoreError, match="already ended"):
            dives.end_dive(session, dive, by="sam")
        later = dives.start_dive(session, "tank", by="sam", at=START)
        with pytest.raises(StoreError, match="before it started"):
            dives.end_dive(session, later, by="sam", at=START - datetime.timedelta(seconds=1))
        assert [e.action for e in audit.entries(session, action_prefix="dive.")][:2] == [
            "dive.start",
            "dive.end",
        ]


def test_unknown_rigs_dives_alarms_and_naive_times_are_refused(store: Store) -> None:
    with store.transaction() as session:
        with pytest.raises(StoreError, match="no rig"):
            dives.start_dive(session, "nowhere", by="sam")
        versions.get_rig(session, "tank", create=True)
        with pytest.raises(StoreError, match="naive"):
            dives.start_dive(session, "tank", by="sam", at=datetime.datetime(2027, 1, 1))
        with pytest.raises(StoreError, match="no dive"):
            dives.add_event(session, 99, "note", by="sam")
        with pytest.raises(StoreError, match="no alarm"):
            dives.acknowledge(session, 99, by="sam")
        with pytest.raises(StoreError, match="level"):
            dives.raise_alarm(session, "cpu_c > 60", "fatal", 70.0)
        with pytest.raises(StoreError, match="kind"):
            dives.add_event(session, dives.start_dive(session, "tank", by="s"), "", by="sam")


def test_events_are_listed_in_time_order(any_store: Store) -> None:
    with any_store.transaction() as session:
        versions.get_rig(session, "tank", create=True)
        dive = dives.start_dive(session, "tank", by="sam", at=START)
        dives.add_event(session, dive, "verge", "-2 steps", by="op", at=START.replace(minute=5))
        dives.add_event(session, dive, "note", "pipe in view", by="op", at=START.replace(minute=1))
        dive_id = dive.id
    with any_store.sessions() as session:
        listed = dives.events(session, dive_id)
        assert [(e.kind, e.text, e.by) for e in listed] == [
            ("note", "pipe in view", "op"),
            ("verge", "-2 steps", "op"),
        ]


def test_alarm_raised_acknowledged_cleared_each_audited(any_store: Store) -> None:
    with any_store.transaction() as session:
        versions.get_rig(session, "tank", create=True)
        dive = dives.start_dive(session, "tank", by="sam", at=START)
        alarm = dives.raise_alarm(
            session, "cpu_c > 60", "critical", 68.5, message="CPU hot", dive=dive, at=START
        )
        other = dives.raise_alarm(
            session, "hum_pct > 70", "warning", 72, at=START + datetime.timedelta(minutes=1)
        )
        alarm_id, other_id = alarm.id, other.id
    with any_store.sessions() as session:
        assert [a.id for a in dives.open_alarms(session)] == [alarm_id, other_id]
    with any_store.transaction() as session:
        dives.acknowledge(session, alarm_id, by="ann")
        with pytest.raises(StoreError, match="already acknowledged by ann"):
            dives.acknowledge(session, alarm_id, by="bob")
        dives.clear(session, alarm_id, by="system")
        with pytest.raises(StoreError, match="already cleared"):
            dives.clear(session, alarm_id, by="system")
        with pytest.raises(StoreError, match="already acknowledged by ann"):
            dives.acknowledge(session, alarm_id, by="bob")
        dives.clear(session, other_id, by="system")  # cleared without an acknowledgement
    with any_store.sessions() as session:
        row = dives.get_alarm(session, alarm_id)
        assert (row.level, row.value, row.message, row.dive_id) == (
            "critical",
            68.5,
            "CPU hot",
            dive.id,
        )
        assert row.raised_at == START and row.acknowledged_by == "ann"
        assert row.acknowledged_at is not None and row.cleared_at is not None
        assert row.raised_at <= row.acknowledged_at <= row.cleared_at
        assert dives.open_alarms(session) == []
        lines = [
            (e.action, e.who, e.after_id)
            for e in reversed(audit.entries(session, action_prefix="alarm."))
        ]
    assert lines == [
        ("alarm.raise", "system", alarm_id),
        ("alarm.raise", "system", other_id),
        ("alarm.acknowledge", "ann", alarm_id),
        ("alarm.clear", "system", alarm_id),
        ("alarm.clear", "system", other_id),
    ]
    with any_store.transaction() as session:  # cleared before anyone saw it: still acknowledged
        late = dives.acknowledge(session, other_id, by="bob")
        assert late.cleared_at is not None and late.acknowledged_by == "bob"


def test_a_failed_transaction_keeps_neither_the_alarm_nor_its_audit_line(store: Store) -> None:
    with pytest.raises(RuntimeError), store.transaction() as session:
        dives.raise_alarm(session, "cpu_c > 60", "warning", 61.0)
        raise RuntimeError("crash before commit")
    with store.sessions() as session:
        assert dives.open_alarms(session) == []
        assert audit.entries(session, action_prefix="alarm.") == []


def test_export_dive_csv_holds_its_samples_and_events_in_time_order(
    any_store: Store, tmp_path: Path
) -> None:
    t0 = START.timestamp()
    telemetry.write_samples(
        any_store,
        [
            (t0 - 1.0, "canister", "cpu_c", 30.0),  # before the dive
            (t0 + 0.5, "canister", "cpu_c", 41.25),
            (t0 + 0.1, "canister", "hum_pct", 50.0),
            (t0 + 10.0, "canister", "cpu_c", 42.0),
            (t0 + 11.0, "canister", "cpu_c", 43.0),  # after it
        ],
    )
    with any_store.transaction() as session:
        versions.get_rig(session, "tank", create=True)
        dive = dives.start_dive(session, "tank", by="sam", at=START)
        dives.add_event(
            session, dive, "note", 'pipe, "big"', by="op", at=START + datetime.timedelta(seconds=1)
        )
        dives.end_dive(session, dive, by="sam", at=START + datetime.timedelta(seconds=10))
        dive_id = dive.id
    out = dives.export_dive_csv(any_store, dive_id, tmp_path / "out" / "dive.csv")
    with out.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert list(rows[0]) == list(dives.CSV_COLUMNS)
    assert [(r["record"], r["channel"], r["value"], r["text"]) for r in rows] == [
        ("dive", "", "", f"dive {dive_id} on rig tank; calibration none active"),
        ("sample", "hum_pct", "50.0", ""),
        ("sample", "cpu_c", "41.25", ""),
        ("event", "", "", 'pipe, "big"'),
        ("sample", "cpu_c", "42.0", ""),
        ("dive", "", "", f"dive {dive_id} ended"),
    ]
    assert [(r["kind"], r["by"]) for r in (rows[0], rows[-1])] == [
        ("dive_start", "sam"),
        ("dive_end", ""),
    ]
    assert float(rows[0]["time_s"]) == t0 and float(rows[-1]["time_s"]) == t0 + 10.0
    assert rows[2]["time_utc"] == "2026-03-01T09:00:00.500000+00:00"
    assert float(rows[2]["time_s"]) == t0 + 0.5
    assert sorted(p.name for p in out.parent.iterdir()) == ["dive.csv"]
    with pytest.raises(StoreError, match="no dive"):
        dives.export_dive_csv(any_store, 999, tmp_path / "x.csv")
