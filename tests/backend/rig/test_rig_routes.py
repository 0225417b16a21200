"""Rig control through the real app on a real port, with the simulated firmware on its pty."""

from __future__ import annotations

from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.backend.rig.rig_app import TIMEOUT_S, headers, rig_audit, seed_store, wait_until
from tests.backend.service_helpers import app_settings, running_app

pytestmark = pytest.mark.slow


@dataclass
class App:
    base: str
    data_dir: Path
    ids: dict[str, int]
    auth: dict[str, dict[str, str]]

    def post(self, path: str, body: Any = None, *, user: str = "op") -> httpx.Response:
        return httpx.post(
            self.base + "/api/rig/" + path, json=body, headers=self.auth[user], timeout=TIMEOUT_S
        )

    def get(self, path: str, *, user: str = "op") -> httpx.Response:
        return httpx.get(self.base + "/api/rig/" + path, headers=self.auth[user], timeout=TIMEOUT_S)

    def ok(self, path: str, body: Any = None, *, user: str = "op") -> dict[str, Any]:
        response = self.post(path, body, user=user)
        assert response.status_code == 200, response.text
        data: dict[str, Any] = response.json()
        return data


@pytest.fixture(scope="module")
def app(tmp_path_factory: pytest.TempPathFactory) -> Iterator[App]:
    tmp_path = tmp_path_factory.mktemp("rig")
    settings = app_settings(tmp_path)
    ids = seed_store(settings.data_dir)
    with running_app(settings) as base:
        auth = {name: headers(base, name) for name in ("op", "sup", "lab1", "adm")}
        rig = App(base, settings.data_dir, ids, auth)
        rig.ok("home", {"wait_s": 10})
        yield rig


@pytest.fixture
def home(app: App) -> App:
    body = app.ok("home", {"wait_s": 10})  # first: 0 lies inside any soft limits
    assert body["arrived"] is True
    app.ok("limits", {"axis": "L", "min_steps": -8, "max_steps": 8})
    app.ok("limits", {"axis": "R", "min_steps": -8, "max_steps": 8})
    return app


def test_verge_reaches_its_position_and_reports_the_angles(home: App) -> None:
    body = home.ok("verge", {"steps": -2, "wait_s": 10})
    assert body["arrived"] is True
    assert body["targets"] == {"L": -2, "R": -2}
    state = body["state"]
    assert state["positions"] == {"L": -2, "R": -2} and state["state"] == "IDLE"
    assert state["verge_steps"] == -2
    angles = state["angles"]
    assert angles["commanded_deg"] == {"L": -11.25, "R": -11.25}
    assert angles["commanded_convergence_deg"] == pytest.approx(22.5)
    # The S=0 water version is active: the pipeline uses it at S=-2 too, flagged, but its angle
    # is no estimate of the angle at S=-2.
    assert state["calibration"]["how"] == "other_position"
    assert state["calibration"]["warnings"] == [
        f"calibration for S=0 used at S=-2 (version {home.ids['active_0']})"
    ]
    assert angles["estimated_convergence_deg"] is None and angles["estimate_source"] is None
    got = home.get("state").json()
    assert got["positions"] == {"L": -2, "R": -2}
    assert got["limits"] == {"L": [-8, 8], "R": [-8, 8]}


def test_at_the_active_versions_position_the_estimate_is_its_yaw(home: App) -> None:
    state = home.get("state").json()
    assert state["verge_steps"] == 0
    assert state["calibration"]["how"] == "exact"
    angles = state["angles"]
    assert angles["commanded_convergence_deg"] == 0.0
    # the stored S=0 calibration measured 0.4 degrees of convergence: the loose mount
    assert angles["estimated_convergence_deg"] == pytest.approx(0.4, abs=1e-9)
    assert angles["estimate_source"] == f"exact (v{home.ids['active_0']})"


def test_move_and_goto_one_axis(home: App) -> None:
    home.ok("move", {"axis": "L", "steps": 2, "wait_s": 10})
    body = home.ok("goto", {"axis": "R", "position": -3, "wait_s": 10})
    assert body["state"]["positions"] == {"L": 2, "R": -3}
    assert body["state"]["verge_steps"] is None  # not symmetric: no verge position
    body = home.ok("move", {"axis": "L", "steps": -1, "wait_s": 10})
    assert body["state"]["positions"] == {"L": 1, "R": -3}


FAR = 40
"""A far target (4 s at 100 ms a step): the stop comes long before the axis gets there."""


def test_stop_mid_move_holds_where_the_axes_are(home: App) -> None:
    home.ok("limits", {"axis": "L", "min_steps": -FAR, "max_steps": FAR})
    home.ok("goto", {"axis": "L", "position": FAR})
    wait_until(lambda: home.get("state").json()["positions"]["L"] >= 3, "the move under way")
    body = home.ok("stop")
    assert body["action"] == "stop"
    # The answer is the rig after the stop (a status at rest came): held, not still moving.
    assert body["arrived"] is True
    stopped = body["state"]
    assert stopped["state"] == "IDLE" and stopped["targets"] == stopped["positions"]
    assert body["targets"] == stopped["targets"] and 0 < stopped["targets"]["L"] < FAR
    settled = home.ok("verge", {"steps": 0, "wait_s": 10})  # waits for rest
    positions = settled["state"]["positions"]
    assert positions == stopped["positions"]
    assert settled["state"]["targets"] == positions
    assert settled["state"]["state"] == "IDLE"
    home.ok("home", {"wait_s": 10})


def test_stop_does_not_wait_for_a_move_that_waits(home: App) -> None:
    home.ok("limits", {"axis": "R", "min_steps": -FAR, "max_steps": FAR})
    with ThreadPoolExecutor(1) as pool:
        waiting = pool.submit(home.post, "goto", {"axis": "R", "position": FAR, "wait_s": 20})
        wait_until(lambda: home.get("state").json()["targets"]["R"] == FAR, "the goto")
        stopped = home.ok("stop")
        moved = waiting.result()
    assert moved.status_code == 200 and moved.json()["arrived"] is True
    held = moved.json()["state"]["positions"]["R"]
    assert 0 < held < FAR  # the waiting goto ended where the stop held the axis
    assert stopped["action"] == "stop"
    home.ok("home", {"wait_s": 10})


def test_home_from_anywhere(home: App) -> None:
    home.ok("verge", {"steps": 3, "wait_s": 10})
    body = httpx.post(home.base + "/api/rig/home", headers=home.auth["op"], timeout=TIMEOUT_S)
    assert body.status_code == 200, body.text  # no body: do not wait
    assert body.json()["targets"] == {"L": 0, "R": 0}
    assert home.ok("home", {"wait_s": 10})["state"]["positions"] == {"L": 0, "R": 0}


def test_soft_limits_are_set_and_refuse_targets_outside_them(home: App) -> None:
    body = home.ok("limits", {"axis": "L", "min_steps": -4, "max_steps": 4})
    assert body["state"]["limits"]["L"] == [-4, 4]
    response = home.post("goto", {"axis": "L", "position": 6})
    assert response.status_code == 422
    assert response.json()["detail"] == (
        "the L target would be 6, outside its soft limits [-4, 4]: nothing moved"
    )
    response = home.post("verge", {"steps": -5})
    assert response.status_code == 422 and "outside its soft limits [-4, 4]" in response.text
    home.ok("goto", {"axis": "L", "position": 3, "wait_s": 10})
    response = home.post("limits", {"axis": "L", "min_steps": -2, "max_steps": 2})
    assert response.status_code == 422
    assert "the L target 3 is outside the new limits [-2, 2]" in response.json()["detail"]
    assert home.get("state").json()["positions"]["L"] == 3


@pytest.mark.parametrize(
    ("path", "body", "field"),
    [
        ("move", {"axis": "L", "steps": 500}, "steps"),
        ("move", {"axis": "X", "steps": 1}, "axis"),
        ("move", {"axis": "L", "steps": 1.5}, "steps"),
        ("move", {"axis": "L"}, "steps"),
        ("goto", {"axis": "R", "position": -65}, "position"),
        ("verge", {"steps": -129}, "steps"),
        ("verge", {"steps": -1, "wait_s": 31}, "wait_s"),
        ("verge", {"step": -1}, "step"),
        ("verge", {"steps": True}, "steps"),
        ("verge", {"steps": "-1"}, "steps"),
        ("verge", {"steps": -1.0}, "steps"),
        ("limits", {"axis": "L", "min_steps": 1, "max_steps": 4}, "min_steps"),
        ("limits", {"axis": "L", "min_steps": -4, "max_steps": 65}, "max_steps"),
        ("auto-verge", {"distance_m": 0}, "distance_m"),
        ("auto-verge", {"distance_m": "inf"}, "distance_m"),
        ("auto-verge", {"distance_m": 1, "table": [{"verge_steps": 0}]}, "distance_m"),
    ],
)
def test_out_of_range_input_is_a_clear_422(app: App, path: str, body: Any, field: str) -> None:
    response = app.post(path, body)
    assert response.status_code == 422, response.text
    errors = response.json()["detail"]
    assert any(field in error["loc"] for error in errors), errors
    assert all(error["msg"] for error in errors)


def test_a_number_json_cannot_hold_is_a_422_too(app: App) -> None:
    # 1e400 parses as inf: FastAPI's own 422 echoed it back and failed (a 500).
    for path, text in [("verge", '{"steps": 1e400}'), ("auto-verge", '{"distance_m": -1e400}')]:
        response = httpx.post(
            app.base + "/api/rig/" + path,
            content=text,
            headers={**app.auth["op"], "content-type": "application/json"},
            timeout=TIMEOUT_S,
        )
        assert response.status_code == 422, response.text
        assert response.json()["detail"][0]["input"] in ("inf", "-inf")


def test_a_repeated_table_row_is_named(app: App) -> None:
    row = {"verge_steps": 0, "distance_m": 1.0, "range_error_percent": 0.5}
    response = app.post("auto-verge", {"distance_m": 1.0, "table": [row, row]})
    assert response.status_code == 422
    assert response.json()["detail"] == "line 2: verge 0 at 1 m appears twice (also line 1)"


def test_support_may_read_but_not_move(app: App) -> None:
    assert app.get("state", user="sup").status_code == 200
    for path, body in [
        ("move", {"axis": "L", "steps": 1}),
        ("goto", {"axis": "L", "position": 1}),
        ("verge", {"steps": -1}),
        ("home", None),
        ("stop", None),
        ("limits", {"axis": "L", "min_steps": -8, "max_steps": 8}),
        ("auto-verge", {"distance_m": 1.0}),
    ]:
        response = app.post(path, body, user="sup")
        assert response.status_code == 403, (path, response.text)
    no_token = httpx.post(app.base + "/api/rig/stop", timeout=TIMEOUT_S)
    assert no_token.status_code == 401


def test_lab_staff_may_stop_but_not_move_and_admin_may_do_both(app: App) -> None:
    assert app.post("stop", user="lab1").status_code == 200
    assert app.post("verge", {"steps": 0}, user="lab1").status_code == 403
    assert app.post("verge", {"steps": 0}, user="adm").status_code == 200
    assert app.post("stop", user="adm").status_code == 200


def test_auto_verge_on_a_small_table(home: App) -> None:
    table = [
        {"verge_steps": s, "distance_m": z, "range_error_percent": e}
        for s, z, e in [
            (0, 1.0, 2.0),
            (0, 2.0, 4.0),
            (-2, 1.0, 0.5),
            (-2, 2.0, 1.5),
            (-4, 1.0, -3.0),
            (-4, 2.0, 0.2),
            (2, 1.0, 0.0),
            (2, 2.0, 0.0),
        ]
    ]
    # At 1.5 m: S=0 +3.0 %, S=-2 +1.0 %, S=-4 -1.4 %; S=2 has no calibration.
    body = home.ok("auto-verge", {"distance_m": 1.5, "table": table, "wait_s": 10})
    assert body["verge_steps"] == -2
    assert body["expected_error_percent"] == pytest.approx(1.0)
    assert body["figures"] == "request"
    # The rows used, with their number in the request's table (1 = first).
    assert body["best"]["rows"] == [
        {"verge_steps": -2, "distance_m": 1.0, "range_error_percent": 0.5, "line": 3},
        {"verge_steps": -2, "distance_m": 2.0, "range_error_percent": 1.5, "line": 4},
    ]
    assert {"verge_steps": 2, "reason": "no approved or active water calibration at S=2"} in (
        body["refused"]
    )
    assert body["command"]["arrived"] is True
    assert body["command"]["state"]["positions"] == {"L": -2, "R": -2}
    # The approved S=-2 version is reported, not activated: the pipeline keeps the active one.
    assert body["not_active"] == [home.ids["approved_m2"]]
    assert body["calibration"]["how"] == "other_position"
    assert body["calibration"]["version_ids"] == [home.ids["active_0"]]
    assert "lab staff" in body["notes"][0]


def test_auto_verge_on_the_stores_figures_and_its_refusals(home: App) -> None:
    # 1-sigma at 1.2 m: S=0 0.6 %, S=-2 0.36 %, S=-4 0.34 %.
    body = home.ok("auto-verge", {"distance_m": 1.2, "wait_s": 10})
    assert body["verge_steps"] == -4 and body["figures"] == "store"
    rows = body["best"]["rows"] + body["runner_up"]["rows"]
    assert rows and all(row["line"] is None for row in rows)  # not from a file or a request
    assert body["command"]["state"]["positions"] == {"L": -4, "R": -4}
    response = home.post("auto-verge", {"distance_m": 4.0})
    assert response.status_code == 422
    assert "refusing to extrapolate" in response.json()["detail"]
    assert home.get("state").json()["positions"] == {"L": -4, "R": -4}


def test_every_command_is_in_the_audit_log(home: App) -> None:
    before = len(rig_audit(home.data_dir))
    home.ok("verge", {"steps": -1, "wait_s": 10})
    assert home.post("goto", {"axis": "R", "position": 60}).status_code == 422
    home.ok("stop", user="lab1")
    lines = rig_audit(home.data_dir)[before:]
    assert [(line["who"], line["action"]) for line in lines] == [
        ("op", "stepper.verge"),
        ("op", "stepper.goto"),
        ("lab1", "stepper.stop"),
    ]
    verge, goto, stop = lines
    assert verge["result"] == "accepted" and verge["steps"] == -1
    assert verge["from"] == [0, 0] and verge["targets"] == [-1, -1]
    assert goto["result"].startswith("refused: the R target would be 60")
    assert stop["result"] == "accepted" and stop["ack_s"] >= 0.0
    every = {line["action"] for line in rig_audit(home.data_dir)}
    assert every >= {
        "stepper.move",
        "stepper.goto",
        "stepper.verge",
        "stepper.home",
        "stepper.stop",
        "stepper.limits",
        "stepper.auto_verge",
    }
