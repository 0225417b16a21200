"""The monitor through the real app on a real port, the firmware simulator on its own pty:
telemetry in the store, alarms raised by heating the canister, pushed live, acknowledged,
cleared, the controller shut down; the serial port vanishing mid-dive; the dive's CSV."""

from __future__ import annotations

import csv
import io
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import httpx
import pytest
from websockets.exceptions import InvalidStatus

from backend.main import create_app
from backend.monitor.rules import RulesError
from tests.backend.monitor.monitor_app import (
    TIMEOUT_S,
    LiveClient,
    alarm_change,
    bearer,
    canister,
    poll,
    seed_users,
    token,
)
from tests.backend.service_helpers import app_settings, free_port, running_app


def latest(base: str, headers: dict[str, str]) -> dict:  # type: ignore[type-arg]
    response = httpx.get(base + "/api/telemetry/latest", headers=headers, timeout=TIMEOUT_S)
    response.raise_for_status()
    return response.json()  # type: ignore[no-any-return]


@pytest.mark.slow
def test_samples_reach_the_store_in_batches_and_every_client_gets_them_live(
    tmp_path: Path,
) -> None:
    seed_users(tmp_path / "var")
    with canister(tmp_path) as server:
        settings = app_settings(tmp_path, serial=server.device_path)
        with running_app(settings) as base:
            sue = bearer(token(base, "sue"))
            t0 = time.time()
            fast = [LiveClient(base, token(base, "sue")) for _ in range(3)]
            stalled = LiveClient(base, token(base, "olga"), read=False)
            try:
                hello = fast[0].wait(lambda m: m["type"] == "hello")
                assert hello["user"] == "sue" and hello["alarms"] == []
                state = poll(lambda: latest(base, sue), lambda s: s["recorder"]["samples"] >= 15)
                for client in fast:  # each gets them all, the stalled one notwithstanding
                    client.wait(lambda m: m["type"] == "sample" and m["sample"]["cpu_c"] > 0)
                    poll(lambda c=client: c.count("sample"), lambda n: n >= 10)
            finally:
                for client in [*fast, stalled]:
                    client.close()
            recorder = state["recorder"]
            assert state["connected"] and state["sample"]["state"] in ("IDLE", "WDOG")
            assert 1 <= recorder["batches"] <= recorder["samples"] / 3  # 5 Hz, one write a second
            assert recorder["dropped"] == recorder["write_errors"] == 0
            t1 = time.time() + 1.0
            history = httpx.get(
                base + "/api/telemetry",
                params={"channel": ["cpu_c", "rh_pct"], "start": t0, "end": t1, "points": 10},
                headers=sue,
                timeout=TIMEOUT_S,
            ).json()
            cpu, rh = history["series"]
            assert (cpu["channel"], cpu["unit"], rh["unit"]) == ("cpu_c", "C", "%")
            assert len(cpu["time"]) <= 10 and sum(cpu["count"]) >= 5
            assert all(lo <= mean <= hi for lo, mean, hi in zip(cpu["min"], cpu["mean"],
                                                              cpu["max"], strict=True))  # fmt: skip
            bad = httpx.get(base + "/api/telemetry", params={"channel": "cpu"}, headers=sue)
            assert bad.status_code == 422 and "unknown channel" in bad.json()["detail"][0]["msg"]
            backwards = httpx.get(base + "/api/telemetry", params={"start": t1, "end": t0},
                                  headers=sue)  # fmt: skip
            assert backwards.status_code == 422
            assert httpx.get(base + "/api/telemetry/latest").status_code == 401
            with pytest.raises(InvalidStatus):
                LiveClient(base, "not-a-token")


def _latched_controller(base: str) -> dict[str, Any]:
    """The health's controller part once it reports the latched ``SHUTDOWN``."""
    deadline = time.monotonic() + TIMEOUT_S
    while True:
        part: dict[str, Any] = httpx.get(base + "/api/health").json()["parts"]["controller"]
        if "SHUTDOWN" in part["detail"] or time.monotonic() > deadline:
            assert not part["ok"], part
            return part
        time.sleep(0.05)


@pytest.mark.slow
def test_heating_the_canister_raises_alarms_pushed_live_and_shuts_the_controller_down(
    tmp_path: Path,
) -> None:
    """In air under full load the CPU heat sink heads for 86 C (the controller cuts at 80):
    the service's critical alarm at 70 C sends SHUTDOWN first, and the canister cools."""
    seed_users(tmp_path / "var")
    with canister(tmp_path, medium="air", time_scale=100.0) as server:
        settings = app_settings(tmp_path, serial=server.device_path)
        with running_app(settings) as base:
            sue, olga = bearer(token(base, "sue")), bearer(token(base, "olga"))
            live = LiveClient(base, token(base, "sue"))
            try:
                live.wait(lambda m: m["type"] == "sample")
                server.sim.load = 1.0
                warning = live.wait(alarm_change("raised", "cpu_warning"))["alarm"]
                assert warning["level"] == "warning" and 60.0 <= warning["value"] < 65.0

                # Acknowledged while the canister heats on (the warning holds until it cools).
                url = f"{base}/api/alarms/{warning['id']}/acknowledge"
                refused = httpx.post(url, headers=sue, timeout=TIMEOUT_S)
                assert refused.status_code == 403
                done = httpx.post(url, headers=olga, timeout=TIMEOUT_S)
                assert done.status_code == 200 and done.json()["acknowledged_by"] == "olga"
                live.wait(alarm_change("acknowledged", "cpu_warning"))
                assert httpx.post(url, headers=olga, timeout=TIMEOUT_S).status_code == 409
                missing = httpx.post(f"{base}/api/alarms/999999/acknowledge", headers=olga)
                assert missing.status_code == 404

                critical = live.wait(alarm_change("raised", "cpu_critical"))["alarm"]
                shutdown = live.wait(lambda m: m["type"] == "shutdown")["shutdown"]
                assert critical["level"] == "critical" and 70.0 <= critical["value"] < 75.0
                assert warning["raised_at"] < critical["raised_at"]
                assert shutdown["sent"] and shutdown["rule"] == "cpu_critical"
                assert server.sim.shutdown_why == "host"  # ours, before the firmware's 80 C
                controller = _latched_controller(base)
                assert "SHUTDOWN latched by cpu_critical at " in controller["detail"], controller
                assert "restart the service" in controller["detail"]

                # The computer is off: the heat sink cools below 68 C, then below 58 C.
                live.wait(alarm_change("cleared", "cpu_critical"))
                cleared = live.wait(alarm_change("cleared", "cpu_warning"))["alarm"]
                assert cleared["acknowledged_by"] == "olga" and cleared["cleared_at"]
                shutdowns = [m for m in live.messages if m["type"] == "shutdown"]
                assert len(shutdowns) == 1  # once
            finally:
                live.close()
            active = httpx.get(base + "/api/alarms", headers=sue, timeout=TIMEOUT_S).json()
            assert not [a for a in active if a["rule"].startswith("cpu_")]
            history = httpx.get(base + "/api/alarms", params={"state": "all"}, headers=sue).json()
            by_rule = {a["rule"]: a for a in history}
            assert by_rule["cpu_critical"]["cleared_at"] and by_rule["cpu_warning"]["cleared_at"]
            assert by_rule["cpu_critical"]["acknowledged_by"] is None  # cleared unacknowledged
            sent = httpx.get(base + "/api/alarms/shutdowns", headers=sue).json()
            assert [(s["rule"], s["sent"]) for s in sent] == [("cpu_critical", True)]
            rules = httpx.get(base + "/api/alarms/rules", headers=sue).json()
            assert {"cpu_warning", "cpu_critical", "rh_rise"} <= {r["name"] for r in rules}


@pytest.mark.slow
def test_the_serial_port_vanishing_mid_dive_is_a_recorded_gap_and_the_service_keeps_running(
    tmp_path: Path,
) -> None:
    seed_users(tmp_path / "var")
    with canister(tmp_path) as server:
        settings = app_settings(
            tmp_path, serial=server.device_path, telemetry_gap_s=1.0, telemetry_batch_s=0.5
        )
        with running_app(settings) as base:
            sue, olga = bearer(token(base, "sue")), bearer(token(base, "olga"))
            poll(lambda: latest(base, sue), lambda s: s["sample"] is not None)
            refused = httpx.post(base + "/api/dives", json={}, headers=sue, timeout=TIMEOUT_S)
            assert refused.status_code == 403
            started = httpx.post(base + "/api/dives", json={"notes": "harbour"}, headers=olga)
            assert started.status_code == 201, started.text
            dive = started.json()
            assert dive["created_by"] == "olga" and dive["ended_at"] is None
            assert httpx.post(base + "/api/dives", json={}, headers=olga).status_code == 409
            current = httpx.get(base + "/api/dives/current", headers=sue).json()
            assert current["id"] == dive["id"]
            events_url = f"{base}/api/dives/{dive['id']}/events"
            note = httpx.post(events_url, json={"text": "pipe in view"}, headers=olga)
            assert note.status_code == 201 and note.json()["kind"] == "note"
            assert httpx.post(events_url, json={"text": "x"}, headers=sue).status_code == 403
            time.sleep(1.0)

            server.vanish()  # the cable is pulled for about 4 s
            poll(lambda: latest(base, sue), lambda s: s["recorder"]["in_gap"])
            health = httpx.get(base + "/api/health", timeout=TIMEOUT_S).json()
            assert not health["parts"]["controller"]["ok"]
            poll(
                lambda: httpx.get(base + "/api/alarms", headers=sue).json(),
                lambda alarms: "telemetry_lost" in [a["rule"] for a in alarms],
            )
            server.reappear()
            state = poll(lambda: latest(base, sue), lambda s: not s["recorder"]["in_gap"])
            assert state["connected"] and state["recorder"]["gaps"] == 1
            poll(
                lambda: httpx.get(base + "/api/alarms", headers=sue).json(),
                lambda alarms: "telemetry_lost" not in [a["rule"] for a in alarms],
            )
            time.sleep(1.0)  # samples after the gap reach the store

            stop_url = f"{base}/api/dives/{dive['id']}/stop"
            stopped = httpx.post(stop_url, headers=olga, timeout=TIMEOUT_S)
            assert stopped.status_code == 200 and stopped.json()["ended_at"]
            assert httpx.post(stop_url, headers=olga).status_code == 409
            assert httpx.get(base + "/api/dives/current", headers=sue).json() is None
            assert httpx.get(base + "/api/dives/424242", headers=sue).status_code == 404

            events = httpx.get(events_url, headers=sue, timeout=TIMEOUT_S).json()
            kinds = [e["kind"] for e in events]
            assert kinds.index("note") < kinds.index("gap") < kinds.index("gap_end")
            assert {"alarm", "alarm_clear"} <= set(kinds)  # telemetry_lost, raised and cleared
            gap = events[kinds.index("gap")]
            assert gap["by"] == "system" and "telemetry stopped" in gap["text"]
            assert "telemetry back after" in events[kinds.index("gap_end")]["text"]

            exported = httpx.get(f"{base}/api/dives/{dive['id']}/export.csv", headers=sue)
            assert exported.status_code == 200
            assert exported.headers["content-type"].startswith("text/csv")
            rows = list(csv.DictReader(io.StringIO(exported.text)))
            samples = [r for r in rows if r["record"] == "sample"]
            assert {"cpu_c", "rh_pct", "supply_v", "link_up"} <= {r["channel"] for r in samples}
            link = [float(r["value"]) for r in samples if r["channel"] == "link_up"]
            assert link == [0.0, 1.0]
            logged = [r["kind"] for r in rows if r["record"] == "event"]
            assert logged == kinds
            times = [float(r["time_s"]) for r in rows]
            assert times == sorted(times)
            exports = settings.data_dir / "exports"
            poll(lambda: list(exports.glob("*.csv")), lambda files: not files)  # once sent


@pytest.mark.slow
def test_a_leak_raises_the_rate_alarm_first_then_humidity_critical_shuts_down(
    tmp_path: Path,
) -> None:
    """Rules from a file (a short rate window for the test); the simulator leaks 2 %/s."""
    rules = tmp_path / "rules.yaml"
    rules.write_text("rules:\n  - {name: rh_rise, threshold: 30, window_s: 8}\n")
    seed_users(tmp_path / "var")
    with canister(tmp_path, rh_pct=45.0) as server:
        settings = app_settings(tmp_path, serial=server.device_path, alarm_rules=rules)
        with running_app(settings) as base:
            live = LiveClient(base, token(base, "sue"))
            try:
                live.wait(lambda m: m["type"] == "sample" and m["sample"]["rh_pct"] is not None)
                server.sim.start_leak(120.0)
                rise = live.wait(alarm_change("raised", "rh_rise"))["alarm"]
                critical = live.wait(alarm_change("raised", "rh_critical"))["alarm"]
                live.wait(lambda m: m["type"] == "shutdown")
            finally:
                live.close()
            assert rise["raised_at"] < critical["raised_at"]
            assert rise["value"] > 30.0  # %/min
            assert 70.0 <= critical["value"] < 75.0
            assert server.sim.shutdown_why == "host"  # before the controller's 75 %
            sue = bearer(token(base, "sue"))
            in_force = httpx.get(base + "/api/alarms/rules", headers=sue).json()
            (rule,) = [r for r in in_force if r["name"] == "rh_rise"]
            assert (rule["threshold"], rule["window_s"], rule["hysteresis"]) == (30.0, 8.0, 2.5)


def test_a_bad_rules_file_stops_the_service_before_it_starts(tmp_path: Path) -> None:
    rules = tmp_path / "rules.yaml"
    rules.write_text("rules:\n  - {name: cpu_warning, threshold: hot}\n")
    with pytest.raises(RulesError, match="cpu_warning: threshold"):
        create_app(app_settings(tmp_path, alarm_rules=rules))


def test_vergecal_serve_refuses_a_bad_rules_file_in_one_line(tmp_path: Path) -> None:
    rules = tmp_path / "rules.json"
    rules.write_text('{"rules": [{"name": "rh_rise", "window_s": -1}]}')
    env = {**os.environ, "VERGECAL_ALARM_RULES": str(rules), "VERGECAL_DATA_DIR": str(tmp_path)}
    done = subprocess.run(
        [str(Path(sys.executable).parent / "vergecal"), "serve", "--port", str(free_port())],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    (line,) = done.stderr.strip().splitlines()
    assert "rules.json" in line and "rh_rise: window_s" in line
