"""How a calibration's errors turn into range errors, and the best verge position for a distance.

**Sensitivity** (ARCHITECTURE.md, domain facts; parallel rectified cameras, focal ``f`` pixels,
baseline ``B``, depth ``Z = f B / d``):

- baseline: ``dZ/dB = Z / B`` (m per m; ``0.01 Z / B`` per cm);
- yaw (about y, the verge axis, of ``R_right_left`` in the ``Rz(roll) Ry(yaw) Rx(pitch)`` order):
  ``dZ/dyaw = -Z^2 / B`` per radian (``-(pi / 180) Z^2 / B`` per degree), because a yaw error
  shifts every right-image column by ``f dyaw`` pixels, i.e. the disparity by ``-f dyaw``;
- disparity: ``dZ/dd = -Z^2 / (f B)`` per pixel;
- focal length: ``dZ/df = Z / f`` per pixel of focal-length error.

Signs are those of a **calibration error** (the calibration's value minus the rig's true one,
as in ``backend.calibration.verged.compare``): a calibration whose baseline is 1 mm too long
reports every depth ``Z / B x 1 mm`` too far. A rig that changes under a fixed calibration gives
the opposite signs; ARCHITECTURE.md's ``dZ/dB ~ -Z/B`` is that case (the rig's baseline grew).
The tank-rig study measured ``0.00979 Z/B`` per cm of Tx and ``0.016 Z^2/B`` per degree of yaw,
98 % and 92 % of these first-order values.

**Recommended verge position**: from a table of measured range errors (verge position in steps,
distance, range error in %), the error of each position at the target distance is interpolated
linearly between the two measured distances around it (signed), never extrapolated; the position
with the smallest ``|error|`` wins.
"""

from __future__ import annotations

import csv
import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from backend.stereo.model import StereoModel
from backend.stereo.rectify import rectification

DEFAULT_DISTANCES_M = (0.5, 1.0, 2.0, 3.0, 5.0)
DISPARITY_ERROR_PX = 1.0
BASELINE_ERROR_M = 0.001
YAW_ERROR_DEG = 0.1
STUDY_DZ_DB_PER_CM = 0.00979
"""Measured on the tank rig: dZ/dTx = 0.00979 Z/B per cm (ARCHITECTURE.md)."""
STUDY_DZ_DYAW_PER_DEG = 0.016
"""Measured on the tank rig: dZ/dphi = 0.016 Z^2/B per degree (ARCHITECTURE.md)."""

TABLE_COLUMNS = ("verge_steps", "distance_m", "range_error_percent")


class SensitivityError(ValueError):
    """Bad distances, or a calibration whose rectification has no usable baseline."""


class ErrorTableError(ValueError):
    """The measured error table is missing, unreadable or malformed (one line, naming the row)."""


class RecommendationError(ValueError):
    """No verge position can be recommended for the target distance (nothing to interpolate)."""


def dz_dbaseline(z_m: float, baseline_m: float) -> float:
    """``dZ/dB = Z / B``: depth error per metre of calibration baseline error (m per m)."""
    return z_m / baseline_m


def dz_dyaw(z_m: float, baseline_m: float) -> float:
    """``dZ/dyaw = -Z^2 / B``: depth error per radian of calibration yaw error, metres."""
    return -(z_m * z_m) / baseline_m


def dz_dfocal(z_m: float, focal_px: float) -> float:
    """``dZ/df = Z / f``: depth error per pixel of calibration focal-length error, metres."""
    return z_m / focal_px


def dz_ddisparity(z_m: float, focal_px: float, baseline_m: float) -> float:
    """``dZ/dd = -Z^2 / (f B)``: depth error per pixel of disparity error, metres."""
    return -(z_m * z_m) / (focal_px * baseline_m)


@dataclass(frozen=True)
class SensitivityAt:
    """Depth sensitivities at one depth ``Z`` (calibration-error signs, see the module doc).

    Attributes:
        distance_m: the depth Z, metres.
        dz_db: dZ/dB, metres per metre of baseline error.
        dz_db_per_cm: dZ/dB, metres per centimetre (the study's unit).
        dz_dyaw_per_deg: dZ/dyaw, metres per degree of yaw error.
        dz_ddisparity_per_px: dZ/dd, metres per pixel of disparity error.
        from_disparity_m: depth error of a +1 px disparity error, metres.
        from_baseline_m: depth error of a +1 mm baseline error, metres.
        from_yaw_m: depth error of a +0.1 degree yaw error, metres.
        study_dz_db_per_cm: the tank study's measured |dZ/dTx| per cm, metres.
        study_dz_dyaw_per_deg: the tank study's measured |dZ/dphi| per degree, metres.
    """

    distance_m: float
    dz_db: float
    dz_db_per_cm: float
    dz_dyaw_per_deg: float
    dz_ddisparity_per_px: float
    from_disparity_m: float
    from_baseline_m: float
    from_yaw_m: float
    study_dz_db_per_cm: float
    study_dz_dyaw_per_deg: float

    def percent(self, error_m: float) -> float:
        """``error_m`` as a percentage of the depth."""
        return 100.0 * error_m / self.distance_m

    def to_dict(self) -> dict[str, float]:
        """JSON form (``_pct`` fields: percent of the distance)."""
        return {
            "distance_m": self.distance_m,
            "dz_db": self.dz_db,
            "dz_db_per_cm_m": self.dz_db_per_cm,
            "dz_dyaw_per_deg_m": self.dz_dyaw_per_deg,
            "dz_ddisparity_per_px_m": self.dz_ddisparity_per_px,
            "from_1px_disparity_m": self.from_disparity_m,
            "from_1px_disparity_pct": self.percent(self.from_disparity_m),
            "from_1mm_baseline_m": self.from_baseline_m,
            "from_1mm_baseline_pct": self.percent(self.from_baseline_m),
            "from_0.1deg_yaw_m": self.from_yaw_m,
            "from_0.1deg_yaw_pct": self.percent(self.from_yaw_m),
            "study_dz_db_per_cm_m": self.study_dz_db_per_cm,
            "study_dz_dyaw_per_deg_m": self.study_dz_dyaw_per_deg,
        }


@dataclass(frozen=True)
class Sensitivity:
    """Sensitivities of one calibration at several depths.

    Attributes:
        focal_px: rectified focal length f, pixels.
        baseline_m: rectified baseline B, metres.
        medium: what the calibration was made in.
        rows: one entry per requested depth, in the order given.
    """

    focal_px: float
    baseline_m: float
    medium: str
    rows: tuple[SensitivityAt, ...]

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {
            "focal_px": self.focal_px,
            "baseline_m": self.baseline_m,
            "medium": self.medium,
            "convention": "calibration errors: calibration value minus the rig's true value",
            "rows": [row.to_dict() for row in self.rows],
        }


def sensitivity(model: StereoModel, distances_m: Iterable[float]) -> Sensitivity:
    """Depth sensitivities of a calibration at the given depths.

    Args:
        model: the stereo calibration (its rectified ``f`` and ``B`` are used).
        distances_m: depths Z along the left optical axis, metres, each > 0.

    Returns:
        The table, one row per depth.

    Raises:
        SensitivityError: no depths, a depth that is not a positive finite number, or a model
            that cannot be rectified.
    """
    distances = [float(z) for z in distances_m]
    if not distances:
        raise SensitivityError("no distances given")
    for z in distances:
        if not (math.isfinite(z) and z > 0.0):
            raise SensitivityError(f"distances must be positive numbers of metres, got {z:g}")
    try:
        rect = rectification(model)
    except ValueError as exc:
        raise SensitivityError(str(exc)) from None
    f, b = rect.focal_px, rect.baseline_m
    yaw_per_deg = math.radians(1.0)
    rows = []
    for z in distances:
        per_m = dz_dbaseline(z, b)
        per_rad = dz_dyaw(z, b)
        per_px = dz_ddisparity(z, f, b)
        rows.append(
            SensitivityAt(
                distance_m=z,
                dz_db=per_m,
                dz_db_per_cm=0.01 * per_m,
                dz_dyaw_per_deg=per_rad * yaw_per_deg,
                dz_ddisparity_per_px=per_px,
                from_disparity_m=per_px * DISPARITY_ERROR_PX,
                from_baseline_m=per_m * BASELINE_ERROR_M,
                from_yaw_m=per_rad * math.radians(YAW_ERROR_DEG),
                study_dz_db_per_cm=STUDY_DZ_DB_PER_CM * z / b,
                study_dz_dyaw_per_deg=STUDY_DZ_DYAW_PER_DEG * z * z / b,
            )
        )
    return Sensitivity(focal_px=f, baseline_m=b, medium=model.medium, rows=tuple(rows))


@dataclass(frozen=True)
class ErrorRow:
    """One measured range error.

    Attributes:
        verge_steps: verge position, steps.
        distance_m: distance of the target, metres.
        range_error_percent: signed range error, percent of the distance.
        line: line of the CSV file it came from (0 when built in code).
    """

    verge_steps: int
    distance_m: float
    range_error_percent: float
    line: int = 0

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {
            "verge_steps": self.verge_steps,
            "distance_m": self.distance_m,
            "range_error_percent": self.range_error_percent,
            "line": self.line,
        }


def load_error_table(path: str | Path) -> tuple[ErrorRow, ...]:
    """Read a measured error table: CSV with columns ``verge_steps,distance_m,range_error_percent``.

    Other columns are ignored. Each row needs an integer verge position, a positive distance in
    metres and a finite error in percent; one (position, distance) pair appears once.

    Raises:
        ErrorTableError: one line naming the file and the first bad row or column.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise ErrorTableError(f"error table {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ErrorTableError(f"cannot read error table {path}: {exc}") from None
    reader = csv.DictReader(text.splitlines())
    header = [name.strip() for name in reader.fieldnames or []]
    missing = [name for name in TABLE_COLUMNS if name not in header]
    if missing:
        raise ErrorTableError(
            f"error table {path}: missing column(s) {', '.join(missing)} "
            f"(the header must name {','.join(TABLE_COLUMNS)})"
        )
    rows = []
    for record in reader:
        line = reader.line_num
        values = {(k or "").strip(): (v or "").strip() for k, v in record.items() if k is not None}
        if not any(values.values()):
            continue
        rows.append(_row(values, line, path))
    try:
        return check_error_table(rows)
    except ErrorTableError as exc:
        raise ErrorTableError(f"error table {path}: {exc}") from None


def _row(values: dict[str, str], line: int, path: Path) -> ErrorRow:
    where = f"error table {path}, line {line}"
    text = values.get("verge_steps", "")
    try:
        steps_f = float(text)
    except ValueError:
        raise ErrorTableError(f"{where}: verge_steps {text!r} is not a number") from None
    if not steps_f.is_integer():
        raise ErrorTableError(f"{where}: verge_steps {text!r} is not a whole number of steps")
    numbers = []
    for name in TABLE_COLUMNS[1:]:
        text = values.get(name, "")
        try:
            value = float(text)
        except ValueError:
            raise ErrorTableError(f"{where}: {name} {text!r} is not a number") from None
        if not math.isfinite(value):
            raise ErrorTableError(f"{where}: {name} {text!r} is not finite")
        numbers.append(value)
    return ErrorRow(int(steps_f), numbers[0], numbers[1], line)


def check_error_table(rows: Iterable[ErrorRow]) -> tuple[ErrorRow, ...]:
    """Validate rows (positive distances, no repeated position and distance, not empty).

    Raises:
        ErrorTableError: naming the first bad row.
    """
    rows = tuple(rows)
    if not rows:
        raise ErrorTableError("the table has no rows")
    seen: dict[tuple[int, float], ErrorRow] = {}
    for row in rows:
        where = f"line {row.line}" if row.line else f"row {row}"
        if not (math.isfinite(row.distance_m) and row.distance_m > 0.0):
            raise ErrorTableError(f"{where}: distance_m must be > 0, got {row.distance_m:g}")
        if not math.isfinite(row.range_error_percent):
            raise ErrorTableError(f"{where}: range_error_percent must be finite")
        key = (row.verge_steps, row.distance_m)
        if key in seen:
            raise ErrorTableError(
                f"{where}: verge {row.verge_steps} at {row.distance_m:g} m appears twice "
                f"(also line {seen[key].line})"
            )
        seen[key] = row
    return rows


@dataclass(frozen=True)
class PositionEstimate:
    """The expected range error of one verge position at the target distance.

    Attributes:
        verge_steps: the position, steps.
        error_percent: interpolated signed range error, percent.
        rows: the one (exact distance) or two (around it) table rows it was interpolated from.
    """

    verge_steps: int
    error_percent: float
    rows: tuple[ErrorRow, ...]

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {
            "verge_steps": self.verge_steps,
            "expected_error_percent": self.error_percent,
            "expected_abs_error_percent": abs(self.error_percent),
            "rows": [row.to_dict() for row in self.rows],
        }


@dataclass(frozen=True)
class VergeRecommendation:
    """The verge position with the smallest expected |range error| at a distance.

    Attributes:
        distance_m: the target distance, metres.
        best: the recommended position and its expected error.
        runner_up: the next best position, or None when only one position covers the distance.
        refused: positions left out, with why (the target lies outside their measured distances).
    """

    distance_m: float
    best: PositionEstimate
    runner_up: PositionEstimate | None
    refused: tuple[tuple[int, str], ...]

    @property
    def verge_steps(self) -> int:
        """The recommended verge position, steps."""
        return self.best.verge_steps

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {
            "distance_m": self.distance_m,
            "verge_steps": self.best.verge_steps,
            "expected_error_percent": self.best.error_percent,
            "best": self.best.to_dict(),
            "runner_up": None if self.runner_up is None else self.runner_up.to_dict(),
            "refused": [{"verge_steps": s, "reason": why} for s, why in self.refused],
        }


def recommend_verge(table: Sequence[ErrorRow], distance_m: float) -> VergeRecommendation:
    """The verge position with the smallest expected |range error| at ``distance_m``.

    Each position's error is interpolated linearly (signed) between its two measured distances
    around the target (or taken as is at a measured distance); a position whose measured
    distances do not reach the target on both sides is refused, not extrapolated.

    Args:
        table: the measured rows (``load_error_table`` or ``check_error_table``).
        distance_m: the target distance, metres.

    Returns:
        The recommendation, its runner-up, and the refused positions with their reasons.

    Raises:
        RecommendationError: a bad distance, or no position measured around it.
        ErrorTableError: a malformed table.
    """
    if not (math.isfinite(distance_m) and distance_m > 0.0):
        raise RecommendationError(f"the target distance must be > 0 m, got {distance_m:g}")
    rows = check_error_table(table)
    by_position: dict[int, list[ErrorRow]] = {}
    for row in rows:
        by_position.setdefault(row.verge_steps, []).append(row)
    estimates = []
    refused = []
    for steps in sorted(by_position):
        measured = sorted(by_position[steps], key=lambda r: r.distance_m)
        estimate = _interpolate(steps, measured, distance_m)
        if estimate is None:
            near, far = measured[0].distance_m, measured[-1].distance_m
            span = f"{near:g} m" if near == far else f"{near:g}-{far:g} m"
            refused.append((steps, f"measured only at {span}; not extrapolated"))
        else:
            estimates.append(estimate)
    if not estimates:
        spans = "; ".join(f"{s}: {why.split(';')[0]}" for s, why in refused)
        raise RecommendationError(
            f"no verge position was measured around {distance_m:g} m ({spans}); "
            f"refusing to extrapolate"
        )
    estimates.sort(key=lambda e: (abs(e.error_percent), e.verge_steps))
    return VergeRecommendation(
        distance_m=float(distance_m),
        best=estimates[0],
        runner_up=estimates[1] if len(estimates) > 1 else None,
        refused=tuple(refused),
    )


def _interpolate(steps: int, measured: list[ErrorRow], z: float) -> PositionEstimate | None:
    """Linear interpolation of one position's error at ``z``, or None outside its distances."""
    for row in measured:
        if row.distance_m == z:
            return PositionEstimate(steps, row.range_error_percent, (row,))
    for near, far in itertools.pairwise(measured):
        if near.distance_m < z < far.distance_m:
            t = (z - near.distance_m) / (far.distance_m - near.distance_m)
            error = near.range_error_percent + t * (
                far.range_error_percent - near.range_error_percent
            )
            return PositionEstimate(steps, error, (near, far))
    return None
