"""Verged extrinsics: each extrinsic parameter as a quadratic function of the stepper position.

From stereo calibrations at three or more symmetric verge positions S (steps, ``verge(S)``), the
six parameters of ``X_right = R_right_left @ X_left + T_right_left`` (yaw, pitch, roll of R in the
ARCHITECTURE.md order ``R = Rz(roll) @ Ry(yaw) @ Rx(pitch)``, and Tx, Ty, Tz) are each fitted as
``p(S) = c0 + c1 S + c2 S^2`` (exact with three positions, least squares with more), as the
convergent-camera study did. The model predicts R, T for any S inside the calibrated range (outside
it only when asked, and the prediction says so), and reports its fit residuals and a
leave-one-position-out cross-validation with the range error the prediction error causes (the
sensitivity formulas of ARCHITECTURE.md: ``dZ ~ -(Z^2/B) dyaw``, ``dZ ~ Z/B dB``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from backend.calibration.board import ChessBoard
from backend.calibration.result import (
    FORMAT_VERSION,
    CameraModel,
    StereoCalibration,
    parse_json,
)
from backend.calibration.uncertainty import rotation_angles
from backend.stereo.sensitivity import dz_dbaseline, dz_dyaw

KIND = "verged_model"
PARAMETERS = ("yaw", "pitch", "roll", "Tx", "Ty", "Tz")
DEGREE = 2
MIN_POSITIONS = DEGREE + 1
RANGE_DISTANCES = (1.0, 2.0, 3.0)


class VergedError(ValueError):
    """The positions cannot give a model, or a prediction was asked outside the calibrated range."""


def rotation_from_angles(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """(3, 3) rotation ``Rz(roll) @ Ry(yaw) @ Rx(pitch)``; the inverse of ``rotation_angles``.

    Args:
        yaw: about y (the verge axis), radians.
        pitch: about x, radians.
        roll: about z, radians.
    """
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    Rz = np.array([[cr, -sr, 0.0], [sr, cr, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cp, -sp], [0.0, sp, cp]])
    return Rz @ Ry @ Rx


def extrinsic_parameters(R_right_left: np.ndarray, T_right_left: np.ndarray) -> np.ndarray:
    """(6,) float64 (yaw, pitch, roll radians, Tx, Ty, Tz in T's unit) of a left-to-right pose."""
    return np.array([*rotation_angles(R_right_left), *np.asarray(T_right_left, np.float64).ravel()])


def extrinsics_from_parameters(params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of ``extrinsic_parameters``: ((3, 3) R_right_left, (3,) T_right_left)."""
    p = np.asarray(params, np.float64)
    return rotation_from_angles(p[0], p[1], p[2]), p[3:6].copy()


def fit_polynomials(steps: np.ndarray, params: np.ndarray, *, degree: int = DEGREE) -> np.ndarray:
    """Least-squares polynomial of each parameter in the verge position (exact if just enough).

    Args:
        steps: (P,) verge positions, steps.
        params: (P, M) parameter values at those positions.
        degree: polynomial degree (P must be at least degree + 1).

    Returns:
        (M, degree + 1) coefficients, lowest power first: ``p(S) = sum_k c[k] S^k``.
    """
    V = np.vander(np.asarray(steps, np.float64), degree + 1, increasing=True)
    coefficients, *_ = np.linalg.lstsq(V, np.asarray(params, np.float64), rcond=None)
    return np.asarray(coefficients.T)


def evaluate(coefficients: np.ndarray, steps: float) -> np.ndarray:
    """(M,) parameters at ``steps`` from (M, K) coefficients (lowest power first)."""
    powers = np.power(float(steps), np.arange(coefficients.shape[1]))
    return np.asarray(coefficients @ powers)


@dataclass(frozen=True)
class RangeErrorAt:
    """Range error at one distance caused by an extrinsic error (lengths in T's unit).

    Attributes:
        distance: Z.
        from_yaw: ``-(Z^2 / B) dyaw``.
        from_baseline: ``(Z / B) dB``.
        error: their sum (signed).
        percent: ``100 |error| / Z``.
    """

    distance: float
    from_yaw: float
    from_baseline: float
    error: float
    percent: float


@dataclass(frozen=True)
class Comparison:
    """Extrinsics against a reference (e.g. predicted vs calibrated, or vs truth).

    Attributes:
        angles_deg: (yaw, pitch, roll) differences, degrees.
        T_mm: (Tx, Ty, Tz) differences, millimetres (T in metres).
        baseline_mm: difference of |T|, millimetres.
        range_error: at each distance, from the yaw and baseline differences.
    """

    angles_deg: tuple[float, float, float]
    T_mm: tuple[float, float, float]
    baseline_mm: float
    range_error: tuple[RangeErrorAt, ...]

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {
            "yaw_deg": self.angles_deg[0],
            "pitch_deg": self.angles_deg[1],
            "roll_deg": self.angles_deg[2],
            "T_mm": list(self.T_mm),
            "baseline_mm": self.baseline_mm,
            "range_error": [
                {
                    "distance_m": r.distance,
                    "from_yaw_m": r.from_yaw,
                    "from_baseline_m": r.from_baseline,
                    "error_m": r.error,
                    "percent": r.percent,
                }
                for r in self.range_error
            ],
        }


def compare(
    R_right_left: np.ndarray,
    T_right_left: np.ndarray,
    R_reference: np.ndarray,
    T_reference: np.ndarray,
    *,
    distances: Sequence[float] = RANGE_DISTANCES,
) -> Comparison:
    """Differences of one pose from a reference pose and the range error they cause.

    Args:
        R_right_left, T_right_left: (3, 3), (3,) the pose to judge (maps left to right).
        R_reference, T_reference: (3, 3), (3,) the reference pose; its |T| is the baseline B.
        distances: depths Z of the range-error table, T's unit.
    """
    d = extrinsic_parameters(R_right_left, T_right_left) - extrinsic_parameters(
        R_reference, T_reference
    )
    baseline = float(np.linalg.norm(T_reference))
    d_baseline = float(np.linalg.norm(T_right_left)) - baseline
    errors = []
    for z in distances:
        from_yaw = dz_dyaw(z, baseline) * float(d[0])
        from_b = dz_dbaseline(z, baseline) * d_baseline
        total = from_yaw + from_b
        errors.append(RangeErrorAt(float(z), from_yaw, from_b, total, 100.0 * abs(total) / z))
    a = np.degrees(d[:3])
    t = 1000.0 * d[3:]
    return Comparison(
        (float(a[0]), float(a[1]), float(a[2])),
        (float(t[0]), float(t[1]), float(t[2])),
        1000.0 * d_baseline,
        tuple(errors),
    )


@dataclass(frozen=True)
class HeldOut:
    """One fold of the leave-one-position-out cross-validation.

    Attributes:
        verge_steps: the position left out.
        degree: polynomial degree fitted to the others (2, or 1 with only two left).
        extrapolated: the position lies outside the range of the others.
        comparison: predicted (from the others) vs calibrated at that position.
    """

    verge_steps: int
    degree: int
    extrapolated: bool
    comparison: Comparison


@dataclass(frozen=True)
class Prediction:
    """The model's extrinsics at one verge position.

    Attributes:
        verge_steps: the position, steps.
        R_right_left: (3, 3) maps left-camera coordinates to right.
        T_right_left: (3,) in the board's unit.
        extrapolated: outside the calibrated positions (asked for with allow_extrapolation).
    """

    verge_steps: float
    R_right_left: np.ndarray = field(compare=False)
    T_right_left: np.ndarray = field(compare=False)
    extrapolated: bool


@dataclass(frozen=True, eq=False)
class VergedModel:
    """Quadratic verged-extrinsics model with the intrinsics it was fitted with.

    Attributes:
        coefficients: (6, 3) per parameter (``PARAMETERS``: radians, board unit) c0, c1, c2 of
            ``p(S) = c0 + c1 S + c2 S^2``, S in steps.
        positions: (P,) calibrated verge positions, steps, increasing.
        calibrated: (P, 6) parameters of the chessboard calibration at each position.
        cross_validation: one fold per position.
        image_size: (width, height), pixels.
        medium: "air" or "water".
        board: the chessboard of the calibrations.
        left, right: the fixed intrinsics.
        provenance: free-form record of the inputs.
    """

    coefficients: np.ndarray
    positions: tuple[int, ...]
    calibrated: np.ndarray
    cross_validation: tuple[HeldOut, ...]
    image_size: tuple[int, int]
    medium: str
    board: ChessBoard
    left: CameraModel
    right: CameraModel
    provenance: dict[str, Any] = field(default_factory=dict)

    @property
    def residuals(self) -> np.ndarray:
        """(P, 6) calibrated minus fitted, degrees for the angles and millimetres for T."""
        fitted = np.array([evaluate(self.coefficients, s) for s in self.positions])
        return _display_units(self.calibrated - fitted)

    def predict(self, verge_steps: float, *, allow_extrapolation: bool = False) -> Prediction:
        """R, T at a verge position.

        Raises:
            VergedError: outside [min, max] of the calibrated positions without
                ``allow_extrapolation``.
        """
        low, high = self.positions[0], self.positions[-1]
        outside = not low <= verge_steps <= high
        if outside and not allow_extrapolation:
            raise VergedError(
                f"verge position {verge_steps:g} is outside the calibrated range [{low}, {high}]"
                " (extrapolation must be asked for explicitly)"
            )
        R, T = extrinsics_from_parameters(evaluate(self.coefficients, verge_steps))
        return Prediction(float(verge_steps), R, T, outside)

    def to_dict(self) -> dict[str, Any]:
        """The model JSON object (``kind: "verged_model"``, see ``docs/calibration.md``)."""
        residuals = self.residuals
        return {
            "kind": KIND,
            "format_version": FORMAT_VERSION,
            "parameters": list(PARAMETERS),
            "units": {"angles": "rad", "translations": "m", "steps": "verge steps"},
            "coefficients": {
                name: self.coefficients[i].tolist() for i, name in enumerate(PARAMETERS)
            },
            "positions": list(self.positions),
            "calibrated": [
                {"verge_steps": s, **dict(zip(PARAMETERS, row.tolist(), strict=True))}
                for s, row in zip(self.positions, self.calibrated, strict=True)
            ],
            "fit_residuals": {
                name: residuals[:, i].tolist() for i, name in enumerate(_DISPLAY_NAMES)
            },
            "fit_residual_rms": {
                name: float(np.sqrt(np.mean(residuals[:, i] ** 2)))
                for i, name in enumerate(_DISPLAY_NAMES)
            },
            "cross_validation": [
                {
                    "verge_steps": h.verge_steps,
                    "degree": h.degree,
                    "extrapolated": h.extrapolated,
                    **h.comparison.to_dict(),
                }
                for h in self.cross_validation
            ],
            "medium": self.medium,
            "image_size": list(self.image_size),
            "board": self.board.to_dict(),
            "left": self.left.to_dict(),
            "right": self.right.to_dict(),
            "provenance": self.provenance,
        }

    def to_json(self, *, indent: int | None = 2) -> str:
        """The model JSON file's text."""
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    @classmethod
    def from_dict(cls, data: Any) -> VergedModel:
        """Read a model JSON object (the cross-validation is recomputed from ``calibrated``).

        The polynomial is refitted from ``calibrated`` and must agree with the file's
        ``coefficients`` (``COEFFICIENT_RTOL``), so the numbers stored are the file's.

        Raises:
            ValueError: not a verged model, a field missing or malformed, or ``coefficients``
                that are not the fit of ``calibrated`` (one line naming the parameter).
        """
        if not isinstance(data, dict) or data.get("kind") != KIND:
            raise ValueError(f"not a verged model (kind must be {KIND!r})")
        try:
            steps = [int(row["verge_steps"]) for row in data["calibrated"]]
            calibrated = np.array(
                [[float(row[name]) for name in PARAMETERS] for row in data["calibrated"]]
            )
            board = data["board"]
            model = fit_verged_parameters(
                steps,
                calibrated,
                image_size=(int(data["image_size"][0]), int(data["image_size"][1])),
                medium=str(data["medium"]),
                board=ChessBoard(int(board["cols"]), int(board["rows"]), float(board["square_m"])),
                left=CameraModel.from_dict(data["left"]),
                right=CameraModel.from_dict(data["right"]),
                provenance=dict(data.get("provenance") or {}),
            )
        except (KeyError, TypeError, IndexError, AttributeError) as exc:
            raise ValueError(f"malformed verged model: {type(exc).__name__} {exc}") from None
        _check_coefficients(data.get("coefficients"), model.coefficients)
        return model

    @classmethod
    def from_json(cls, text: str) -> VergedModel:
        """Read the model JSON file's text (see ``from_dict``)."""
        return cls.from_dict(parse_json(text))


COEFFICIENT_RTOL = 1e-9
"""How far a file's ``coefficients`` may be from the refit of its ``calibrated`` (relative): a
file this module wrote refits to the same numbers; an edited one does not."""


def _check_coefficients(recorded: Any, fitted: np.ndarray) -> None:
    """Refuse a file whose ``coefficients`` are missing or are not the fit of ``calibrated``.

    Args:
        recorded: the file's ``coefficients`` object (parameter name -> [c0, c1, c2]).
        fitted: (6, K) the refit, ``PARAMETERS`` order.

    Raises:
        ValueError: one line naming the parameter that disagrees.
    """
    if not isinstance(recorded, dict):
        raise ValueError("field 'coefficients' is missing (an object: parameter -> [c0, c1, c2])")
    for i, name in enumerate(PARAMETERS):
        row = recorded.get(name)
        field_name = f"coefficients.{name}"
        if row is None:
            raise ValueError(f"field {field_name!r} is missing")
        try:
            values = np.asarray(row, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"field {field_name!r} must be a list of numbers") from None
        if values.shape != fitted[i].shape or not np.all(np.isfinite(values)):
            raise ValueError(
                f"field {field_name!r} must be {fitted.shape[1]} finite numbers, got {row!r}"
            )
        scale = np.maximum(np.abs(values), np.abs(fitted[i]))
        bad = np.abs(values - fitted[i]) > COEFFICIENT_RTOL * scale + 1e-300
        if np.any(bad):
            k = int(np.argmax(bad))
            raise ValueError(
                f"field {field_name!r} disagrees with the fit of 'calibrated' "
                f"({values[k]:.6g} vs {fitted[i][k]:.6g})"
            )


_DISPLAY_NAMES = ("yaw_deg", "pitch_deg", "roll_deg", "Tx_mm", "Ty_mm", "Tz_mm")


def _display_units(params: np.ndarray) -> np.ndarray:
    """(..., 6) radians and metres -> degrees and millimetres."""
    out = np.array(params, np.float64)
    out[..., :3] = np.degrees(out[..., :3])
    out[..., 3:] *= 1000.0
    return out


def _cross_validate(
    steps: np.ndarray, calibrated: np.ndarray, distances: Sequence[float]
) -> tuple[HeldOut, ...]:
    folds = []
    for k, s in enumerate(steps):
        keep = np.arange(len(steps)) != k
        degree = min(DEGREE, int(keep.sum()) - 1)
        coefficients = fit_polynomials(steps[keep], calibrated[keep], degree=degree)
        R_p, T_p = extrinsics_from_parameters(evaluate(coefficients, s))
        R_c, T_c = extrinsics_from_parameters(calibrated[k])
        outside = not steps[keep].min() <= s <= steps[keep].max()
        comparison = compare(R_p, T_p, R_c, T_c, distances=distances)
        folds.append(HeldOut(int(s), degree, bool(outside), comparison))
    return tuple(folds)


def fit_verged_parameters(
    verge_steps: Sequence[int],
    calibrated: np.ndarray,
    *,
    image_size: tuple[int, int],
    medium: str,
    board: ChessBoard,
    left: CameraModel,
    right: CameraModel,
    provenance: dict[str, Any] | None = None,
    distances: Sequence[float] = RANGE_DISTANCES,
) -> VergedModel:
    """Fit the model to extrinsic parameters already known at each position.

    Args:
        verge_steps: (P,) distinct verge positions, steps (P >= 3).
        calibrated: (P, 6) yaw, pitch, roll (radians), Tx, Ty, Tz (board unit) at each.
        image_size, medium, board, left, right: what the calibrations share.
        provenance: free-form record of the inputs.
        distances: depths of the cross-validation's range-error table.

    Raises:
        VergedError: fewer than 3 positions, or a position given twice.
    """
    steps = [int(s) for s in verge_steps]
    if len(steps) < MIN_POSITIONS:
        raise VergedError(
            f"need calibrations at {MIN_POSITIONS} or more verge positions, got {len(steps)}"
        )
    repeated = sorted({s for s in steps if steps.count(s) > 1})
    if repeated:
        raise VergedError(f"verge position(s) given more than once: {repeated}")
    params = np.asarray(calibrated, np.float64)
    if params.shape != (len(steps), len(PARAMETERS)):
        raise VergedError(f"calibrated must be ({len(steps)}, 6), got shape {params.shape}")
    order = np.argsort(steps)
    s_sorted = np.asarray(steps, np.float64)[order]
    params = params[order]
    return VergedModel(
        coefficients=fit_polynomials(s_sorted, params),
        positions=tuple(int(s) for s in s_sorted),
        calibrated=params,
        cross_validation=_cross_validate(s_sorted, params, distances),
        image_size=image_size,
        medium=medium,
        board=board,
        left=left,
        right=right,
        provenance=dict(provenance or {}),
    )


def fit_verged(
    calibrations: Sequence[tuple[int, StereoCalibration]],
    *,
    provenance: dict[str, Any] | None = None,
) -> VergedModel:
    """Fit the model to stereo calibrations at several verge positions.

    The calibrations must share their intrinsics (solve each position with
    ``calibrate_stereo(..., intrinsics=...)``); they are kept in the model.

    Args:
        calibrations: (verge steps, calibration) per position, 3 or more distinct positions.
        provenance: free-form record of the inputs.

    Raises:
        VergedError: fewer than 3 positions, a repeated position, or calibrations of different
            image sizes, media or intrinsics.
    """
    if not calibrations:
        raise VergedError(f"need calibrations at {MIN_POSITIONS} or more verge positions, got 0")
    first = calibrations[0][1]
    for steps, calib in calibrations:
        if calib.image_size != first.image_size or calib.medium != first.medium:
            raise VergedError(
                f"position {steps}: {calib.medium} {calib.image_size} differs from "
                f"{first.medium} {first.image_size}"
            )
        same = all(
            np.array_equal(getattr(calib, side).K, getattr(first, side).K)
            and np.array_equal(getattr(calib, side).dist, getattr(first, side).dist)
            for side in ("left", "right")
        )
        if not same:
            raise VergedError(
                f"position {steps}: other intrinsics than position {calibrations[0][0]} "
                "(solve every position with the same fixed intrinsics)"
            )
    return fit_verged_parameters(
        [s for s, _ in calibrations],
        np.array([extrinsic_parameters(c.R_right_left, c.T_right_left) for _, c in calibrations]),
        image_size=first.image_size,
        medium=first.medium,
        board=first.board,
        left=first.left,
        right=first.right,
        provenance=provenance,
    )


def predicted_calibration(
    model: VergedModel,
    verge_steps: float,
    *,
    allow_extrapolation: bool = False,
    provenance: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """A ``kind: "stereo"`` calibration JSON object predicted by the model (``vergecal measure``).

    It has the contract fields of a chessboard calibration file, with the rectification of the
    predicted pose, no per-view metrics (``rms_px`` and the epipolar errors are null, no views),
    and ``provenance.method`` saying it was predicted (and whether it was extrapolated).

    Raises:
        VergedError: outside the calibrated range without ``allow_extrapolation``.
    """
    p = model.predict(verge_steps, allow_extrapolation=allow_extrapolation)
    R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(
        model.left.K,
        model.left.dist,
        model.right.K,
        model.right.dist,
        model.image_size,
        p.R_right_left,
        p.T_right_left,
        flags=cv2.CALIB_ZERO_DISPARITY,
        alpha=-1,
    )
    note = "extrapolated" if p.extrapolated else "predicted"
    return {
        "kind": "stereo",
        "model": "pinhole",
        "format_version": FORMAT_VERSION,
        "medium": model.medium,
        "image_size": list(model.image_size),
        "board": model.board.to_dict(),
        "left": model.left.to_dict(),
        "right": model.right.to_dict(),
        "R": p.R_right_left.tolist(),
        "T": p.T_right_left.tolist(),
        "baseline_m": float(np.linalg.norm(p.T_right_left)),
        "rms_px": None,
        "epipolar_rms_px": None,
        "epipolar_mean_abs_px": None,
        "views_used": 0,
        "views_rejected": [],
        "per_view_rms_px": {},
        "rectification": {
            "R1": R1.tolist(),
            "R2": R2.tolist(),
            "P1": P1.tolist(),
            "P2": P2.tolist(),
            "Q": Q.tolist(),
        },
        "verge_steps": p.verge_steps,
        "extrapolated": p.extrapolated,
        "verged_positions": list(model.positions),
        "provenance": {
            "method": f"{note} by the verged model at S={p.verge_steps:g} "
            f"(calibrated positions {list(model.positions)})",
            **(provenance or {}),
        },
    }
