"""The built-in simulator's URL options and its knobs, through the real app on a real port:
``VERGECAL_SERIAL=sim?...`` checked at start, ``PUT /api/sim/controller`` heating the canister
until the alarms go (training), 409 on another port, audited; fast alarms still acknowledged."""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest

from backend.hardware_checks import ConfigError, check_serial_url, check_urls
from backend.sim_controller import SimOptions, is_simulated, parse_sim_url
from calib_store import audit
from calib_store.db import open_store
from tests.backend.monitor.monitor_app import (
    TIMEOUT_S,
    LiveClient,
    alarm_change,
    bearer,
    seed_users,
    token,
)
from tests.backend.service_helpers import app_settings, running_app


def test_sim_urls_take_the_options_of_rig_simulate_and_refuse_bad_ones() -> None:
    assert parse_sim_url("sim") == SimOptions()
    assert parse_sim_url("sim?medium=air&load=0.6&time_scale=50&leak=2&seed=3&ambient=30") == (
        SimOptions(medium="air", load=0.6, time_scale=50.0, leak=2.0, seed=3, ambient_c=30.0)
    )
    assert is_simulated("sim?load=1") and not is_simulated("simulator") and is_simulated("sim")
    for url, why in (
        ("sim?lode=1", "unknown option.*lode.*known: medium, load"),
        ("sim?load=2", "load must be within 0..1"),
        ("sim?load=x", "load must be a number"),
        ("sim?time_scale=0", "time_scale must be within"),
        ("sim?medium=oil", "medium must be water or air"),
        ("sim?leak=-1", "leak must be within"),
        ("sim?load=1&load=0", "given twice"),
        ("sim?seed=1.5", "seed must be an integer"),
    ):
        with pytest.raises(ValueError, match=why):
            check_serial_url(url)


def test_vergecal_serve_refuses_a_bad_sim_url_naming_the_setting(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="VERGECAL_SERIAL: unknown option"):
        check_urls(app_settings(tmp_path, serial="sim?heat=1"))


@pytest.mark.slow
def test_an_operator_heats_the_builtin_simulator_until_the_alarms_go_and_acknowledges_them(
    tmp_path: Path,
) -> None:
    seed_users(tmp_path / "var")
    settings = app_settings(
        tmp_path, serial="sim?medium=air&time_scale=100", live=False, viewer=False
    )
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=TIMEOUT_S) as http:
        sue, olga = bearer(token(base, "sue")), bearer(token(base, "olga"))
        state = http.get("/api/sim/controller", headers=sue).json()
        assert (state["medium"], state["time_scale"], state["load"]) == ("air", 100.0, 0.0)
        assert http.put("/api/sim/controller", json={"load": 1}, headers=sue).status_code == 403
        bad = http.put("/api/sim/controller", json={"load": 1.5}, headers=olga)
        assert bad.status_code == 422
        dive = http.post("/api/dives", json={"notes": "training"}, headers=olga).json()
        live = LiveClient(base, token(base, "sue"))
        try:
            live.wait(lambda m: m["type"] == "sample")
            heated = http.put("/api/sim/controller", json={"load": 1.0}, headers=olga)
            assert heated.status_code == 200 and heated.json()["load"] == 1.0
            live.wait(alarm_change("raised", "cpu_critical"))
            live.wait(lambda m: m["type"] == "shutdown")
            # The computer is off; at 100x the alarms clear in seconds, nobody acknowledged.
            cleared = live.wait(alarm_change("cleared", "cpu_critical"))["alarm"]
            assert cleared["acknowledged_by"] is None
            history = http.get("/api/alarms", params={"state": "all"}, headers=sue).json()
            listed = [a for a in history if a["id"] == cleared["id"]]
            assert listed and listed[0]["cleared_at"]  # still in the list ...
            unseen = http.get("/api/alarms", params={"state": "unacknowledged"}, headers=sue)
            assert cleared["id"] in [a["id"] for a in unseen.json()]
            seen = http.post(f"/api/alarms/{cleared['id']}/acknowledge", headers=olga)
            assert seen.status_code == 200 and seen.json()["acknowledged_by"] == "olga"
            unseen = http.get("/api/alarms", params={"state": "unacknowledged"}, headers=sue)
            assert cleared["id"] not in [a["id"] for a in unseen.json()]
            ack = live.wait(
                lambda m: m["type"] == "dive_event" and m["event"]["kind"] == "alarm_ack"
            )
            assert ack["event"]["by"] == "olga"  # ... and acknowledged by a person
            clear = live.wait(
                lambda m: (
                    m["type"] == "dive_event"
                    and m["event"]["text"].startswith("cpu_critical cleared:")
                )
            )["event"]
            assert clear["text"].endswith("back under 68 C (hysteresis)"), clear["text"]
        finally:
            live.close()
        http.put("/api/sim/controller", json={"load": 0.2, "ambient_c": 18.0}, headers=olga)
        assert http.get(f"/api/dives/{dive['id']}", headers=sue).status_code == 200
    store = open_store(settings.data_dir)
    try:
        with store.sessions() as session:
            lines = [
                (e.who, e.details["changed"])
                for e in reversed(audit.entries(session, action_prefix="sim."))
            ]
    finally:
        store.close()
    assert lines == [("olga", {"load": 1.0}), ("olga", {"load": 0.2, "ambient_c": 18.0})]


@pytest.mark.slow
def test_the_knobs_are_refused_when_the_controller_is_not_the_simulator(tmp_path: Path) -> None:
    seed_users(tmp_path / "var")
    settings = app_settings(tmp_path, serial="loop://", live=False, viewer=False)
    with running_app(settings) as base:
        olga = bearer(token(base, "olga"))
        refused = httpx.put(base + "/api/sim/controller", json={"load": 1.0}, headers=olga)
        assert refused.status_code == 409 and "not the built-in simulator" in refused.text
        assert httpx.get(base + "/api/sim/controller", headers=olga).status_code == 409
