"""Verged-model, underwater and distance-curve jobs through the real app on 127.0.0.1.

Small simulated captures (half size, no supersampling, seed 1, the 9x6 board of 72 mm squares;
rendered once for the module): chessboard pairs in air at verge 0 (the intrinsics, by a stereo
job), -1 and -2; in-water chessboard pairs; pipe pairs in water with their label images; the
spot target at known distances. Each kind runs to its draft version and its numbers are compared
with the installed ``vergecal`` on the same inputs (the input versions written to files as the
store holds them). Then: a maris job cancelled mid-search (its worker gone), bad inputs refused
with nothing queued, an engine error, and ``support`` refused for every kind.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from calib_store import blobs, versions
from calib_store.db import open_store
from hw.sim import Board, capture
from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, role_headers
from tests.backend.cli_helpers import run_vergecal
from tests.backend.jobs.jobs_app import upload, wait_job, zip_tree
from tests.backend.service_helpers import app_settings, running_app

pytestmark = pytest.mark.slow

BOARD = Board(cols=9, rows=6, square_m=0.072, margin_m=0.072)
BOARD_ARGS = {"board": "9x6", "square_m": 0.072}
RENDERS: dict[str, dict[str, Any]] = {
    "air": {"pairs": 8, "medium": "air", "verge_steps": 0, "board": BOARD},
    "verge-1": {"pairs": 5, "medium": "air", "verge_steps": -1, "board": BOARD},
    "verge-2": {"pairs": 5, "medium": "air", "verge_steps": -2, "board": BOARD},
    "water": {"pairs": 6, "medium": "water", "board": BOARD},
    "pipes": {"target": "pipes", "pairs": 2, "medium": "water"},
    "spot": {"target": "spot", "pairs": 7, "medium": "water", "seed": 5},
}
FINAL = ("finished", "failed", "cancelled")


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """The running app, a client, a user of each role, a reader of its store, the renders."""
    root = tmp_path_factory.mktemp("calibration_jobs")
    renders = {}
    for name, spec in RENDERS.items():
        spec = dict(spec)
        seed = spec.pop("seed", 1)
        renders[name] = root / name
        capture(renders[name], seed=seed, image_scale=0.5, supersample=1, **spec)
    settings = app_settings(root / "app", admin_password=ADMIN_PASSWORD, live=False)
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=60) as client:
        store = open_store(settings.data_dir, migrate=False)
        roles = role_headers(client)
        datasets = {}
        for name, folder in renders.items():
            response = upload(client, roles["operator"], zip_tree(folder), f"{name}.zip")
            assert response.status_code == 201, response.text
            datasets[name] = response.json()["dataset"]
        yield {
            "client": client,
            "roles": roles,
            "store": store,
            "renders": renders,
            "datasets": datasets,
            "work": root,
        }
        store.close()


def start(served: dict[str, Any], body: dict[str, Any]) -> dict[str, Any]:
    """``POST /api/jobs`` as the operator; the queued job."""
    response = served["client"].post("/api/jobs", json=body, headers=served["roles"]["operator"])
    assert response.status_code == 201, response.text
    job: dict[str, Any] = response.json()
    assert job["state"] == "queued" and job["kind"] == body["kind"]
    return job


def follow(served: dict[str, Any], job_id: int) -> list[dict[str, Any]]:
    """Every distinct state of the job seen by polling, to its end."""
    seen: list[dict[str, Any]] = []

    def record(job: dict[str, Any]) -> bool:
        key = ("state", "stage", "percent")
        if not seen or any(job[k] != seen[-1][k] for k in key):
            seen.append(job)
        return job["state"] in FINAL

    wait_job(served["client"], served["roles"]["operator"], job_id, record, "an end")
    return seen


def run(served: dict[str, Any], body: dict[str, Any]) -> tuple[list[dict[str, Any]], Any]:
    """Run a job to its end; (the states seen, its version's row as a dict with parameters)."""
    updates = follow(served, start(served, body)["id"])
    assert updates[-1]["state"] == "finished", updates[-1]
    percents = [u["percent"] for u in updates]
    assert percents == sorted(percents) and percents[-1] == 100.0
    with served["store"].sessions() as session:
        version = versions.get_version(session, updates[-1]["result_version_id"])
        data = versions.version_dict(version, parameters=True)
        data["files"] = sorted(blobs.manifest(version.dataset)) if version.dataset else []
    return updates, data


def version_file(served: dict[str, Any], version_id: int, name: str) -> Path:
    """The version's document written to a file, as the store holds it (the CLI's input)."""
    with served["store"].sessions() as session:
        parameters = versions.get_version(session, version_id).parameters
    path: Path = served["work"] / name
    path.write_text(json.dumps(parameters), encoding="utf-8")
    return path


def cli(*argv: str | Path) -> dict[str, Any]:
    """``vergecal ARGV... --json``, which must succeed; its JSON."""
    done = run_vergecal(*argv, "--json")
    assert done.returncode == 0, done.stderr
    data: dict[str, Any] = json.loads(done.stdout)
    return data


@pytest.fixture(scope="module")
def intrinsics(served: dict[str, Any]) -> int:
    """A chessboard stereo version of the air pairs at verge 0, made by a stereo job."""
    body = {"kind": "stereo", "dataset": served["datasets"]["air"], "verge_steps": 0}
    _, version = run(served, {**body, **BOARD_ARGS})
    assert version["method"] == "chessboard"
    version_id: int = version["id"]
    return version_id


@pytest.fixture(scope="module")
def true_air(served: dict[str, Any]) -> int:
    """The simulator's true in-air calibration (verge 0), imported as a version by lab staff.

    The underwater methods start from it: the small renders' own chessboard calibration is not
    good enough for the refractive fit (its port distance runs to the edge of its range).
    """
    truth = json.loads((served["renders"]["air"] / "truth.json").read_text(encoding="utf-8"))
    doc = {
        "kind": "stereo",
        "model": "pinhole",
        "medium": "air",
        "image_size": truth["left"]["image_size"],
        "board": truth["board"],
        "left": {"K": truth["left"]["K"], "dist": truth["left"]["dist"], "rms_px": 0.0},
        "right": {"K": truth["right"]["K"], "dist": truth["right"]["dist"], "rms_px": 0.0},
        "R": truth["R"],
        "T": truth["T"],
        "verge_steps": 0,
    }
    response = served["client"].post(
        "/api/versions/import",
        files={"file": ("truth_air.json", json.dumps(doc).encode())},
        headers=served["roles"]["lab"],
    )
    assert response.status_code == 201, response.text
    version_id: int = response.json()["id"]
    return version_id


def test_a_verged_job_fits_the_model_the_cli_fits(served: dict[str, Any], intrinsics: int) -> None:
    datasets, renders = served["datasets"], served["renders"]
    positions = [
        {"verge_steps": -2, "dataset": datasets["verge-2"]},
        {"verge_steps": -1, "dataset": datasets["verge-1"]},
        {"verge_steps": 0, "dataset": datasets["air"]},
    ]
    updates, version = run(
        served, {"kind": "verged", "intrinsics": intrinsics, "positions": positions}
    )
    stages = [u["stage"] for u in updates]
    # polling sees most stages, not every one: the long ones
    assert any(s.startswith("S=-2 detect ") for s in stages), stages
    assert any(s.startswith("S=0 detect ") for s in stages), stages
    assert any(u["eta_s"] is not None and u["eta_s"] > 0 for u in updates)
    assert (version["kind"], version["state"], version["medium"]) == (
        "verged_model",
        "draft",
        "air",
    )
    assert version["verge_steps"] == [-2, -1, 0] and version["parent"] == intrinsics
    assert version["created_by"] == "operator"
    assert {"fit_residual_rms", "cross_validation"} <= set(version["metrics"])
    assert sum(1 for n in version["files"] if n.startswith("verge-2/left/")) == 5
    assert sum(1 for n in version["files"] if n.startswith("verge+0/corners/")) == 16

    expected = cli(
        "calibrate",
        "verged",
        "--intrinsics",
        version_file(served, intrinsics, "intrinsics.json"),
        "--position",
        f"-2={renders['verge-2']}",
        "--position",
        f"-1={renders['verge-1']}",
        "--position",
        f"0={renders['air']}",
    )
    model = version["parameters"]
    for name, coefficients in expected["coefficients"].items():
        assert model["coefficients"][name] == pytest.approx(coefficients, rel=1e-9, abs=1e-12)
    assert model["fit_residual_rms"] == pytest.approx(expected["fit_residual_rms"], abs=1e-9)
    assert version["metrics"]["fit_residual_rms"] == model["fit_residual_rms"]
    for fold, reference in zip(
        model["cross_validation"], expected["cross_validation"], strict=True
    ):
        assert fold["verge_steps"] == reference["verge_steps"]
        assert fold["yaw_deg"] == pytest.approx(reference["yaw_deg"], abs=1e-9)
        assert fold["baseline_mm"] == pytest.approx(reference["baseline_mm"], abs=1e-9)


def test_an_underwater_scale_job_is_the_cli_scale(served: dict[str, Any], true_air: int) -> None:
    _, version = run(served, {"kind": "underwater", "air": true_air, "method": "scale"})
    assert (version["kind"], version["medium"], version["method"]) == ("stereo", "water", "scale")
    assert version["parent"] == true_air and version["verge_steps"] == 0
    assert version["files"] == []
    expected = cli(
        "calibrate",
        "underwater",
        "--air",
        version_file(served, true_air, "true_air.json"),
        "--method",
        "scale",
    )
    for side in ("left", "right"):
        K = np.ravel(version["parameters"][side]["K"])
        assert K == pytest.approx(np.ravel(expected[side]["K"]), abs=1e-12)
        assert version["parameters"][side]["dist"] == expected[side]["dist"]
    assert version["parameters"]["underwater"] == expected["underwater"]


def test_a_maris_job_reports_its_stages_and_matches_the_cli(
    served: dict[str, Any], true_air: int
) -> None:
    body = {"kind": "underwater", "air": true_air, "method": "maris"}
    updates, version = run(served, {**body, "dataset": served["datasets"]["pipes"]})
    stages = [u["stage"] for u in updates]
    searched = [u for u in updates if u["stage"].startswith("search ")]
    assert len(searched) >= 2, stages  # the search takes seconds: polling sees it move
    assert (version["medium"], version["method"]) == ("water", "maris")
    assert sum(1 for n in version["files"] if n.startswith("masks/")) == 2  # kept by the upload
    expected = cli(
        "calibrate",
        "underwater",
        "--air",
        version_file(served, true_air, "true_air.json"),
        "--method",
        "maris",
        "--pairs",
        served["renders"]["pipes"],
    )
    details, reference = version["parameters"]["underwater"], expected["underwater"]
    for key in ("dk1", "dk2", "j_best_m", "j_zero_m", "evaluations", "points_per_pair"):
        assert details[key] == pytest.approx(reference[key], rel=1e-9), key
    assert version["parameters"]["left"]["dist"] == pytest.approx(expected["left"]["dist"])


def test_a_refractive_job_fits_the_ports_the_cli_fits(
    served: dict[str, Any], true_air: int
) -> None:
    body = {"kind": "underwater", "air": true_air, "method": "refractive"}
    updates, version = run(served, {**body, "dataset": served["datasets"]["water"]})
    stages = [u["stage"] for u in updates]
    assert any(s.startswith("detect ") for s in stages), stages
    assert (
        version["method"] == "refractive"
        and version["medium"] == "water"
        and version["parameters"]["model"] == "refractive"
    )
    assert sum(1 for n in version["files"] if n.startswith("corners/")) == 12
    expected = cli(
        "calibrate",
        "underwater",
        "--air",
        version_file(served, true_air, "true_air.json"),
        "--method",
        "refractive",
        "--pairs",
        served["renders"]["water"],
    )
    details, reference = version["parameters"]["underwater"], expected["underwater"]
    for side in ("left", "right"):
        assert details[side]["distance_m"] == pytest.approx(reference[side]["distance_m"], 1e-9)
        assert details[side]["rms_px"] == pytest.approx(reference[side]["rms_px"], rel=1e-9)
        assert version["parameters"][side]["port"] == expected[side]["port"]

    # the ports of that version on the air calibration again (another verge position's, in use)
    _, again = run(served, {**body, "port_from": version["id"]})
    assert again["method"] == "refractive" and again["files"] == []
    assert again["parameters"]["underwater"]["ports_from"] == f"version {version['id']}"
    for side in ("left", "right"):
        assert again["parameters"][side]["port"] == version["parameters"][side]["port"]


def _spot_distances(served: dict[str, Any]) -> dict[str, float]:
    truth = json.loads((served["renders"]["spot"] / "truth.json").read_text(encoding="utf-8"))
    return {v["name"]: v["spot"]["distance_m"] for v in truth["views"] if v["spot"]}


def test_a_curve_job_fits_the_curve_the_cli_fits(served: dict[str, Any]) -> None:
    distances = _spot_distances(served)
    body = {
        "kind": "curve",
        "dataset": served["datasets"]["spot"],
        "background": "0001",
        "distances": distances,
        "verge_steps": 0,
    }
    updates, version = run(served, body)
    stages = [u["stage"] for u in updates]
    assert any(s.startswith("locate ") for s in stages), stages
    assert (version["kind"], version["medium"], version["verge_steps"]) == (
        "distance_curve",
        "water",
        0,
    )
    assert "points.csv" in version["files"]

    folder = served["renders"]["spot"]
    manifest = folder / "points.csv"
    lines = ["left,right,distance_m"]
    lines += [f"left/{n}.png,right/{n}.png,{d!r}" for n, d in distances.items()]
    manifest.write_text("\n".join(lines) + "\n", encoding="utf-8")
    expected = cli(
        "calibrate",
        "curve",
        "--manifest",
        manifest,
        "--background-left",
        folder / "left" / "0001.png",
        "--background-right",
        folder / "right" / "0001.png",
        "--verge-steps",
        "0",
    )
    curve = version["parameters"]
    for key in ("a", "b", "a_sigma", "b_sigma", "rmse_m", "max_error_percent", "points_used"):
        assert curve[key] == pytest.approx(expected[key], rel=1e-9), key
    assert version["metrics"]["rmse_percent"] == pytest.approx(expected["rmse_percent"])


def test_a_curve_job_on_too_few_points_is_refused_at_once(served: dict[str, Any]) -> None:
    two = dict(list(_spot_distances(served).items())[:2])
    body = {"kind": "curve", "dataset": served["datasets"]["spot"], "background": "0001"}
    client, operator = served["client"], served["roles"]["operator"]
    before = len(client.get("/api/jobs", headers=operator).json())
    response = client.post("/api/jobs", json={**body, "distances": two}, headers=operator)
    assert response.status_code == 422, response.text
    assert "at least 3 target pairs" in response.json()["detail"][0]["msg"]
    assert len(client.get("/api/jobs", headers=operator).json()) == before  # nothing queued


def test_cancelling_a_running_maris_job_kills_it(served: dict[str, Any], true_air: int) -> None:
    client, operator = served["client"], served["roles"]["operator"]
    body = {
        "kind": "underwater",
        "air": true_air,
        "method": "maris",
        "dataset": served["datasets"]["pipes"],
        "search": "exhaustive",
    }
    job = start(served, body)
    running = wait_job(
        client,
        operator,
        job["id"],
        lambda j: j["stage"].startswith("search ") or j["state"] in FINAL,
        "the search",
    )
    assert running["state"] == "running" and running["worker_pid"], running
    response = client.post(f"/api/jobs/{job['id']}/cancel", headers=operator)
    assert response.status_code == 200, response.text
    assert response.json()["state"] == "cancelled"
    with pytest.raises(ProcessLookupError):
        os.kill(running["worker_pid"], 0)  # killed and reaped
    done = client.get(f"/api/jobs/{job['id']}", headers=operator).json()
    assert done["state"] == "cancelled" and done["result_version_id"] is None
    with served["store"].sessions() as session:
        notes = [v.notes for v in versions.list_versions(session)]
    assert not any(f"job {job['id']} " in n for n in notes)


def _jobs_count(served: dict[str, Any]) -> int:
    listed = served["client"].get("/api/jobs?limit=1000", headers=served["roles"]["operator"])
    return len(listed.json())


def test_bad_inputs_are_refused_before_anything_is_queued(
    served: dict[str, Any], intrinsics: int, true_air: int
) -> None:
    client, operator, datasets = served["client"], served["roles"]["operator"], served["datasets"]
    scaled = run(served, {"kind": "underwater", "air": true_air, "method": "scale"})[1]["id"]
    positions = [
        {"verge_steps": s, "dataset": datasets[n]}
        for s, n in ((-2, "verge-2"), (-1, "verge-1"), (0, "air"))
    ]
    verged = {"kind": "verged", "intrinsics": intrinsics, "positions": positions}
    maris = {"kind": "underwater", "air": true_air, "method": "maris", "dataset": datasets["pipes"]}
    curve = {
        "kind": "curve",
        "dataset": datasets["spot"],
        "background": "0001",
        "distances": {"0002": 1.0, "0003": 2.0, "0004": 3.0},
    }
    cases: list[tuple[dict[str, Any], int, str]] = [
        ({**verged, "intrinsics": 99999}, 422, "no version 99999"),
        ({**verged, "intrinsics": scaled}, 422, "scale calibration"),
        ({**verged, "positions": positions[:2]}, 422, "3 or more verge positions"),
        ({**verged, "positions": [*positions[:2], positions[0]]}, 422, "more than once"),
        ({**verged, "positions": [*positions[:2], {"verge_steps": 3, "dataset": 99999}]}, 404, ""),
        ({**verged, "board": "9x6"}, 422, "board and square_m together"),
        ({**maris, "air": scaled}, 422, "is a water calibration"),
        ({**maris, "air": 99999}, 422, "no version 99999"),
        ({**maris, "dataset": None}, 422, "needs a dataset"),
        ({**maris, "method": "scale"}, 422, "takes no dataset"),
        ({**maris, "method": "refractive"}, 422, "this job needs 3 or more"),
        ({**maris, "dk_step": 0.007}, 422, "whole number"),
        ({**maris, "method": "refractive", "search": "fast"}, 422, "search does not apply"),
        ({**maris, "method": "refractive", "dataset": None, "port_from": scaled}, 422, "no ports"),
        ({**maris, "range_m": [3, 1]}, 422, "range_m"),
        ({**curve, "background": "0099"}, 422, "no pair '0099'"),
        ({**curve, "distances": {"0002": 1.0, "0042": 2.0}}, 422, "no pair '0042'"),
        ({**curve, "distances": {"0001": 1.0, "0002": 2.0}}, 422, "is the background"),
        ({**curve, "distances": {"0002": -1.0}}, 422, "greater than 0"),
        ({**curve, "dataset": 99999}, 404, "no dataset 99999"),
        ({**curve, "kind": "sonar"}, 422, "does not match any of the expected tags"),
    ]
    before = _jobs_count(served)
    for body, status, message in cases:
        response = client.post("/api/jobs", json=body, headers=operator)
        assert response.status_code == status, (body, response.text)
        assert message in response.text, (body, response.text)
    assert _jobs_count(served) == before


def test_support_may_not_start_a_job_of_any_kind(served: dict[str, Any]) -> None:
    client, support = served["client"], served["roles"]["support"]
    bodies = [
        {"kind": "verged", "intrinsics": 1, "positions": []},
        {"kind": "underwater", "air": 1, "method": "scale"},
        {"kind": "curve", "dataset": 1, "background": "0001", "distances": {}},
    ]
    before = _jobs_count(served)
    for body in bodies:
        response = client.post("/api/jobs", json=body, headers=support)
        assert response.status_code == 403 and "support" in response.json()["detail"], body
    assert _jobs_count(served) == before
