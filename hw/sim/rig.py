"""The simulated rig description (``--rig RIG.json``): a validated frozen dataclass.

Every field is optional; the defaults describe the AVT Mako G125C tank rig of ARCHITECTURE.md
("Simulated rig description"). ``load_rig`` reads and validates a JSON file; any unknown key, wrong
type or shape, or impossible value raises ``RigError`` with one message naming the field.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from hw.sim.camera import PinholeCamera

SIDES = ("left", "right")
BORDER_SAMPLES = 9  # points per image edge checked for an invertible distortion


class RigError(ValueError):
    """A rig description that cannot describe a physical rig (message names the field)."""


@dataclass(frozen=True)
class MountTilt:
    """Bounds of the fixed per-camera mounting error, degrees (drawn uniformly within +-bound)."""

    pitch: float = 0.1
    roll: float = 0.1


@dataclass(frozen=True)
class FlatPort:
    """A flat glass port perpendicular to the optical axis.

    Attributes:
        distance_m: optical centre to the inner glass face along the optical axis, metres.
        thickness_m: glass thickness, metres.
        n_glass: refractive index of the glass.
    """

    distance_m: float = 0.03
    thickness_m: float = 0.008
    n_glass: float = 1.49


@dataclass(frozen=True)
class RigDescription:
    """The simulated stereo rig: two pinhole cameras with Brown distortion on a verging mount.

    Per-camera fields are ``[left, right]``. ``fx = fy = focal_mm / (pixel_size_um * 1e-3)``
    pixels, ``cx = w / 2 + offset_x``, ``cy = h / 2 + offset_y``. ``baseline_m`` is the distance
    between the two pivot axes (the baseline at steps (0, 0)); ``pivot_offset_m`` is the vector from
    a pivot axis to the camera's optical centre in the mount frame at pivot angle 0 (the untilted
    camera frame at steps 0), metres. ``seed``
    draws the rig's fixed properties (the mount tilt); the session seed of ``SimRig`` draws slop,
    views and noise.
    """

    image_size: tuple[int, int] = (1292, 964)
    pixel_size_um: float = 3.75
    focal_mm: tuple[float, float] = (6.094, 6.167)
    principal_offset_px: tuple[tuple[float, float], tuple[float, float]] = ((0.0, 0.0), (0.0, 0.0))
    distortion: tuple[tuple[float, ...], tuple[float, ...]] = (
        (-0.12, 0.05, 0.0, 0.0, 0.0),
        (-0.12, 0.05, 0.0, 0.0, 0.0),
    )
    baseline_m: float = 0.29
    pivot_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.02)
    deg_per_step: float = 5.625
    verge_slop_deg: float = 0.3
    mount_tilt_deg: MountTilt = field(default_factory=MountTilt)
    port: FlatPort = field(default_factory=FlatPort)
    n_water: float = 1.333
    attenuation_per_m: float = 0.2
    backscatter: float = 0.1
    noise_sigma: float = 1.0
    sync_skew_ms: float = 0.0
    seed: int = 0

    def K(self, side: str) -> np.ndarray:  # noqa: N802 (the camera matrix is K everywhere)
        """(3, 3) float64 in-air camera matrix of ``side`` ("left" or "right"), pixels."""
        i = SIDES.index(side)
        f_px = self.focal_mm[i] / (self.pixel_size_um * 1e-3)
        w, h = self.image_size
        ox, oy = self.principal_offset_px[i]
        return np.array([[f_px, 0.0, w / 2 + ox], [0.0, f_px, h / 2 + oy], [0.0, 0.0, 1.0]])

    def dist(self, side: str) -> np.ndarray:
        """(5,) float64 Brown distortion of ``side`` in OpenCV order (k1, k2, p1, p2, k3)."""
        return np.array(self.distortion[SIDES.index(side)], dtype=np.float64)

    def to_dict(self) -> dict[str, Any]:
        """The full description as JSON-ready data, defaults filled in (``load_rig`` reads it)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, MountTilt | FlatPort):
                out[f.name] = {g.name: getattr(value, g.name) for g in fields(value)}
            else:
                out[f.name] = _lists(value)
        return out


def load_rig(path: str | Path | None) -> RigDescription:
    """Read a rig description JSON file; ``None`` gives the default tank rig.

    Raises:
        RigError: the file is missing or unreadable, is not valid JSON, or a field is invalid.
    """
    if path is None:
        return RigDescription()
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise RigError(f"cannot read rig description {path}: {exc.strerror or exc}") from exc
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise RigError(
            f"rig description {path} is not valid JSON: {exc.msg} (line {exc.lineno})"
        ) from exc
    return rig_from_dict(data)


def rig_from_dict(data: Any) -> RigDescription:
    """Validate a decoded JSON object into a ``RigDescription`` (missing fields take defaults)."""
    if not isinstance(data, Mapping):
        raise RigError("rig description must be a JSON object")
    unknown = sorted(set(data) - set(_PARSERS))
    if unknown:
        raise RigError(f"rig description has unknown field {unknown[0]!r}")
    values = {name: _PARSERS[name](name, value) for name, value in data.items()}
    rig = RigDescription(**values)
    w, h = rig.image_size
    for i, side in enumerate(SIDES):
        ox, oy = rig.principal_offset_px[i]
        if not (0 < w / 2 + ox < w and 0 < h / 2 + oy < h):
            raise RigError(
                f"rig field 'principal_offset_px' puts the {side} principal point outside"
            )
        _check_invertible(rig, side)
    return rig


def _check_invertible(rig: RigDescription, side: str) -> None:
    """Raise ``RigError`` unless the distortion of ``side`` inverts along the image border.

    The border (corners included, at the outer pixel edges) holds the largest image radii, so a
    lens model that folds over inside the image fails there first.
    """
    camera = PinholeCamera(K=rig.K(side), dist=rig.dist(side), image_size=rig.image_size)
    w, h = rig.image_size
    u = np.linspace(-0.5, w - 0.5, BORDER_SAMPLES)
    v = np.linspace(-0.5, h - 0.5, BORDER_SAMPLES)
    border = np.concatenate(
        [
            np.column_stack([u, np.full_like(u, v[0])]),
            np.column_stack([u, np.full_like(u, v[-1])]),
            np.column_stack([np.full_like(v, u[0]), v]),
            np.column_stack([np.full_like(v, u[-1]), v]),
        ]
    )
    try:
        camera.undistort(border)
    except ValueError:
        coeffs = list(rig.distortion[SIDES.index(side)])
        raise RigError(
            f"rig field 'distortion' of the {side} camera {coeffs} does not invert over the "
            "image (the lens model folds over before the image corners)"
        ) from None


def _lists(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_lists(v) for v in value]
    return value


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise RigError(f"rig field {name!r} must be a finite number, got {value!r}")
    return float(value)


def _numbers(name: str, value: Any, shape: tuple[int, ...]) -> tuple[Any, ...]:
    """Parse nested lists of numbers of exactly ``shape`` into nested tuples of floats."""
    array = np.asarray(value, dtype=object) if isinstance(value, list) else None
    if array is None or array.shape != shape:
        text = "x".join(str(n) for n in shape)
        raise RigError(f"rig field {name!r} must be a {text} list of numbers, got {value!r}")
    return _floats(name, value)


def _floats(name: str, value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_floats(name, v) for v in value)
    return _number(name, value)


def _positive(name: str, value: Any) -> float:
    number = _number(name, value)
    if number <= 0:
        raise RigError(f"rig field {name!r} must be > 0, got {value!r}")
    return number


def _non_negative(name: str, value: Any) -> float:
    number = _number(name, value)
    if number < 0:
        raise RigError(f"rig field {name!r} must be >= 0, got {value!r}")
    return number


def _index(name: str, value: Any) -> float:
    number = _number(name, value)
    if not 1.0 <= number <= 3.0:
        raise RigError(f"rig field {name!r} must be a refractive index in [1, 3], got {value!r}")
    return number


def _image_size(name: str, value: Any) -> tuple[int, int]:
    if (
        not isinstance(value, list)
        or len(value) != 2
        or not all(
            isinstance(v, int) and not isinstance(v, bool) and 16 <= v <= 8192 for v in value
        )
    ):
        raise RigError(f"rig field {name!r} must be [w, h], integers in 16..8192, got {value!r}")
    return (value[0], value[1])


def _focal(name: str, value: Any) -> tuple[float, ...]:
    focal = _numbers(name, value, (2,))
    if min(focal) <= 0:
        raise RigError(f"rig field {name!r} must be positive, got {value!r}")
    return focal


def _distortion(name: str, value: Any) -> tuple[tuple[float, ...], ...]:
    dist = _numbers(name, value, (2, 5))
    for coeffs in dist:
        if max(abs(c) for c in coeffs) > 2.0:
            raise RigError(f"rig field {name!r} coefficients must lie within +-2, got {value!r}")
    return dist


def _angle(name: str, value: Any) -> float:
    number = _non_negative(name, value)
    if number > 45:
        raise RigError(f"rig field {name!r} must be within 0..45 degrees, got {value!r}")
    return number


def _step_angle(name: str, value: Any) -> float:
    number = _positive(name, value)
    if number > 90:
        raise RigError(f"rig field {name!r} must be within 0..90 degrees, got {value!r}")
    return number


def _seed(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise RigError(f"rig field {name!r} must be a non-negative integer, got {value!r}")
    return value


def _record(cls: type, parsers: dict[str, Callable[[str, Any], Any]]) -> Callable[[str, Any], Any]:
    def parse(name: str, value: Any) -> Any:
        if not isinstance(value, Mapping):
            raise RigError(f"rig field {name!r} must be an object with keys {sorted(parsers)}")
        unknown = sorted(set(value) - set(parsers))
        if unknown:
            raise RigError(f"rig field {name!r} has unknown key {unknown[0]!r}")
        return cls(**{k: parsers[k](f"{name}.{k}", v) for k, v in value.items()})

    return parse


def _unit_interval(name: str, value: Any) -> float:
    number = _non_negative(name, value)
    if number > 1:
        raise RigError(f"rig field {name!r} must be within 0..1, got {value!r}")
    return number


_PARSERS: dict[str, Callable[[str, Any], Any]] = {
    "image_size": _image_size,
    "pixel_size_um": _positive,
    "focal_mm": _focal,
    "principal_offset_px": lambda n, v: _numbers(n, v, (2, 2)),
    "distortion": _distortion,
    "baseline_m": _positive,
    "pivot_offset_m": lambda n, v: _numbers(n, v, (3,)),
    "deg_per_step": _step_angle,
    "verge_slop_deg": _angle,
    "mount_tilt_deg": _record(MountTilt, {"pitch": _angle, "roll": _angle}),
    "port": _record(
        FlatPort, {"distance_m": _positive, "thickness_m": _non_negative, "n_glass": _index}
    ),
    "n_water": _index,
    "attenuation_per_m": _non_negative,
    "backscatter": _unit_interval,
    "noise_sigma": _non_negative,
    "sync_skew_ms": _number,
    "seed": _seed,
}
