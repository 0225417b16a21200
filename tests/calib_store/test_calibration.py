"""The calibration document: the files ``backend.stereo.calib_file`` accepts, and no others."""

from __future__ import annotations

import copy
import json
import math
import re
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from backend.stereo.calib_file import CalibrationFileError, stereo_model_from_dict
from calib_store.calibration import CalibrationError, normalize_calibration, stereo_parameters

PORT = {"distance_m": 0.03, "thickness_m": 0.008, "n_glass": 1.49, "n_water": 1.333}


def base() -> dict[str, Any]:
    """A small valid pinhole document with extra fields."""
    K = [[800.0, 0.0, 320.0], [0.0, 801.0, 240.0], [0.0, 0.0, 1.0]]
    return {
        "kind": "stereo",
        "model": "pinhole",
        "medium": "air",
        "image_size": [640, 480],
        "left": {"K": K, "dist": [-0.1, 0.01, 0.0, 0.0, 0.0], "rms_px": 0.2, "note": "l"},
        "right": {"K": K, "dist": [-0.1, 0.01, 0.0, 0.0, 0.0], "rms_px": 0.3},
        "R": np.eye(3).tolist(),
        "T": [-0.29, 0.0, 0.0],
        "rms_px": 0.25,
        "provenance": {"argv": ["calibrate"], "created_at": "2026-12-14T00:00:00Z"},
    }


def refractive(d: dict[str, Any]) -> None:
    d["model"], d["medium"] = "refractive", "water"
    d["left"]["port"] = dict(PORT)
    d["right"]["port"] = dict(PORT)


def setter(path: str, value: Any) -> Callable[[dict[str, Any]], None]:
    """A change of the document: set the field at a dotted path (``left.K``)."""

    def change(d: dict[str, Any]) -> None:
        *parents, last = path.split(".")
        for p in parents:
            d = d[p]
        d[last] = value

    return change


def deleter(path: str) -> Callable[[dict[str, Any]], None]:
    def change(d: dict[str, Any]) -> None:
        *parents, last = path.split(".")
        for p in parents:
            d = d[p]
        del d[last]

    return change


def rot_z(angle: float) -> list[list[float]]:
    c, s = math.cos(angle), math.sin(angle)
    return [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]


CHANGES: dict[str, Callable[[dict[str, Any]], None]] = {
    "valid": lambda d: None,
    "kind missing": deleter("kind"),
    "kind verged": setter("kind", "verged_model"),
    "model unknown": setter("model", "fisheye"),
    "medium unknown": setter("medium", "vacuum"),
    "refractive ok": refractive,
    "refractive in air": lambda d: (refractive(d), d.update(medium="air")),
    "refractive without port": lambda d: (refractive(d), d["left"].pop("port")),
    "port distance in mm": lambda d: (refractive(d), d["left"]["port"].update(distance_m=30.0)),
    "port n_water missing": lambda d: (refractive(d), d["right"]["port"].pop("n_water")),
    "pinhole with a bogus port": setter("left.port", "ignored"),
    "image_size float integral": setter("image_size", [640.0, 480.0]),
    "image_size fractional": setter("image_size", [640.5, 480]),
    "image_size zero": setter("image_size", [0, 480]),
    "image_size three": setter("image_size", [640, 480, 3]),
    "image_size bool": setter("image_size", [True, 480]),
    "K 3x2": setter("left.K", [[800.0, 0.0], [0.0, 800.0], [0.0, 0.0]]),
    "K negative focal": setter("left.K", [[-800.0, 0, 320], [0, 800, 240], [0, 0, 1]]),
    "K last row": setter("right.K", [[800.0, 0, 320], [0, 800, 240], [0, 0, 2]]),
    "K lower triangle": setter("right.K", [[800.0, 0, 320], [1, 800, 240], [0, 0, 1]]),
    "K skew": setter("right.K", [[800.0, 0.5, 320], [0, 800, 240], [0, 0, 1]]),
    "K string": setter("left.K", [[800.0, 0, "320"], [0, 800, 240], [0, 0, 1]]),
    "K missing": deleter("left.K"),
    "dist 4": setter("left.dist", [0.1, 0.0, 0.0, 0.0]),
    "dist 8": setter("left.dist", [0.1] * 8),
    "dist 14": setter("right.dist", [0.0] * 14),
    "dist nan": setter("left.dist", [math.nan, 0.0, 0.0, 0.0, 0.0]),
    "dist inf": setter("left.dist", [math.inf, 0.0, 0.0, 0.0, 0.0]),
    "rms negative": setter("left.rms_px", -0.1),
    "rms missing": deleter("right.rms_px"),
    "rms bool": setter("right.rms_px", True),
    "R not a rotation": setter("R", [[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
    "R reflection": setter("R", [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
    "R rotated": setter("R", rot_z(0.2)),
    "R 2x3": setter("R", [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
    "T zero": setter("T", [0.0, 0.0, 0.0]),
    "T two": setter("T", [-0.29, 0.0]),
    "T missing": deleter("T"),
    "left not an object": setter("left", [1, 2]),
    "stereo rms a string": setter("rms_px", "n/a"),
}


@pytest.mark.parametrize("name", CHANGES)
def test_accepts_and_refuses_what_calib_file_does(name: str) -> None:
    doc = base()
    CHANGES[name](doc)
    data = json.loads(json.dumps(doc))  # what a file holds
    try:
        stereo_model_from_dict(copy.deepcopy(data))
        backend_error = None
    except CalibrationFileError as exc:
        backend_error = str(exc)
    try:
        normalize_calibration(data)
        ours = None
    except CalibrationError as exc:
        ours = str(exc)
    assert (ours is None) == (backend_error is None), (ours, backend_error)
    if ours is not None and backend_error is not None:
        assert re.findall(r"'[^']*'", ours)[:1] == re.findall(r"'[^']*'", backend_error)[:1]


def test_top_level_must_be_an_object() -> None:
    with pytest.raises(CalibrationError, match="top level"):
        normalize_calibration([base()])


def test_normalised_document_keeps_every_field_and_is_stable() -> None:
    doc = base()
    doc["baseline_m"] = 99.0  # derived: recomputed
    doc["R"] = rot_z(0.1)
    before = copy.deepcopy(doc)
    out = normalize_calibration(doc)
    assert doc == before  # the input is not changed
    assert list(out)[:10] == [
        "kind", "model", "format_version", "medium", "image_size",
        "left", "right", "R", "T", "baseline_m",
    ]  # fmt: skip
    assert out["baseline_m"] == pytest.approx(0.29, abs=1e-15)
    assert out["format_version"] == 1
    assert out["provenance"] == doc["provenance"] and out["rms_px"] == 0.25
    assert out["left"]["note"] == "l"
    assert out["R"] == doc["R"] and out["left"]["K"] == doc["left"]["K"]
    assert normalize_calibration(out) == out
    assert json.dumps(normalize_calibration(json.loads(json.dumps(out)))) == json.dumps(out)


def test_parameters_are_arrays_with_units() -> None:
    doc = base()
    refractive(doc)
    params = stereo_parameters(doc)
    assert params.image_size == (640, 480) and params.model == "refractive"
    assert params.left.K.shape == (3, 3) and params.right.dist.shape == (5,)
    assert params.left.port == PORT
    assert params.baseline_m == pytest.approx(0.29)
    assert params.rms_px == 0.25
