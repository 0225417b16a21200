"""A dive through restarts of the real app on one data dir: a clean stop and the start after it
are in the dive's log (the hole in its samples explained), and what may be added once it ended."""

from __future__ import annotations

import csv
import datetime
import io
import re
from pathlib import Path

import httpx
import pytest

from tests.backend.monitor.monitor_app import TIMEOUT_S, bearer, poll, seed_users, token
from tests.backend.service_helpers import app_settings, running_app

RESTARTED = re.compile(
    r"^service restarted: no telemetry from (\S+)Z to (\S+)Z \((\d+) s\)$"
)  # fmt: skip


def _utc(text: str) -> datetime.datetime:
    return datetime.datetime.fromisoformat(text).replace(tzinfo=datetime.UTC)


def _samples(base: str, headers: dict[str, str]) -> int:
    response = httpx.get(base + "/api/telemetry/latest", headers=headers, timeout=TIMEOUT_S)
    return int(response.json()["recorder"]["samples"])


@pytest.mark.slow
def test_a_restart_mid_dive_is_in_its_log_and_notes_after_its_end_are_marked(
    tmp_path: Path,
) -> None:
    seed_users(tmp_path / "var")

    with running_app(app_settings(tmp_path, live=False, viewer=False)) as base:
        olga = bearer(token(base, "olga"))
        poll(lambda: _samples(base, olga), lambda n: n >= 5)
        dive = httpx.post(base + "/api/dives", json={"notes": "lake"}, headers=olga).json()
        poll(lambda: _samples(base, olga), lambda n: n >= 10)
    # The service is down here: the dive's samples have a hole.
    with running_app(app_settings(tmp_path, live=False, viewer=False)) as base:  # same data dir
        olga, sue = bearer(token(base, "olga")), bearer(token(base, "sue"))
        assert httpx.get(base + "/api/dives/current", headers=sue).json()["id"] == dive["id"]
        events_url = f"{base}/api/dives/{dive['id']}/events"
        events = httpx.get(events_url, headers=sue, timeout=TIMEOUT_S).json()
        kinds = [e["kind"] for e in events]
        assert kinds == ["calibration", "service_stop", "service_restart"], kinds
        stop, restart = events[1], events[2]
        assert (stop["text"], stop["by"], restart["by"]) == ("service stopped", "system", "system")
        match = RESTARTED.match(restart["text"])
        assert match, restart["text"]
        since, until, seconds = _utc(match[1]), _utc(match[2]), int(match[3])
        stopped_at = datetime.datetime.fromisoformat(stop["at"])
        assert abs((since - stopped_at).total_seconds()) < 0.1  # the clean stop's line
        assert until >= since and seconds == round((until - since).total_seconds())

        # Support reads everything, changes nothing: the supervisor annotates as an operator.
        assert httpx.post(events_url, json={"text": "x"}, headers=sue).status_code == 403
        wrong = httpx.post(events_url, json={"kind": "post_dive_note", "text": "x"}, headers=olga)
        assert wrong.status_code == 409
        stop_url = f"{base}/api/dives/{dive['id']}/stop"
        ended = httpx.post(stop_url, headers=olga, timeout=TIMEOUT_S).json()["ended_at"]
        late = httpx.post(events_url, json={"text": "debrief: visibility 3 m"}, headers=olga)
        assert late.status_code == 201 and late.json()["kind"] == "post_dive_note"
        assert late.json()["at"] >= ended
        sighting = httpx.post(
            events_url, json={"kind": "sighting", "text": "a seal"}, headers=olga
        )  # fmt: skip
        assert sighting.status_code == 409
        assert f"dive {dive['id']} ended at" in sighting.json()["detail"]
        exported = httpx.get(f"{base}/api/dives/{dive['id']}/export.csv", headers=sue)
        rows = list(csv.DictReader(io.StringIO(exported.text)))
        logged = [r["kind"] for r in rows if r["record"] == "event"]
        assert logged[-1] == "post_dive_note" and "service_restart" in logged
