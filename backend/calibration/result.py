"""``StereoCalibration``: the result of a chessboard stereo calibration and its JSON file.

The calibration JSON file is the hand-over to ``vergecal measure`` and the store; its format is
written down in ``docs/calibration.md``. Lengths are in the unit of the board's square (metres
normally); angles in radians unless a field name ends in ``_deg``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from backend.calibration.board import ChessBoard
from backend.calibration.coverage import Coverage
from backend.calibration.uncertainty import Uncertainty

FORMAT_VERSION = 1
MEDIA = ("air", "water")


def parse_json(text: str) -> Any:
    """``json.loads`` whose error is a ``ValueError`` saying "malformed JSON: ..." (one line)."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"malformed JSON: {exc}") from None


@dataclass(frozen=True, eq=False)
class CameraModel:
    """Pinhole intrinsics of one camera.

    Attributes:
        K: (3, 3) float64 camera matrix, pixels.
        dist: (n,) float64 distortion in OpenCV order (k1, k2, p1, p2, k3, ...).
        rms_px: RMS reprojection error of its own calibration, pixels.
    """

    K: np.ndarray
    dist: np.ndarray
    rms_px: float

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {"K": self.K.tolist(), "dist": self.dist.ravel().tolist(), "rms_px": self.rms_px}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CameraModel:
        """Inverse of ``to_dict``."""
        K = np.asarray(data["K"], np.float64)
        if K.shape != (3, 3):
            raise ValueError(f"K must be 3x3, got shape {K.shape}")
        return cls(K, np.asarray(data["dist"], np.float64).ravel(), float(data["rms_px"]))


@dataclass(frozen=True, eq=False)
class Rectification:
    """``cv2.stereoRectify`` output: rotations (3, 3), projections (3, 4) per camera, Q (4, 4)."""

    R1: np.ndarray
    R2: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    Q: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {k: getattr(self, k).tolist() for k in ("R1", "R2", "P1", "P2", "Q")}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Rectification:
        """Inverse of ``to_dict``."""
        return cls(*(np.asarray(data[k], np.float64) for k in ("R1", "R2", "P1", "P2", "Q")))


@dataclass(frozen=True)
class Rejection:
    """A view left out as an outlier: its stereo per-view RMS and the threshold it exceeded."""

    name: str
    rms_px: float
    threshold_px: float


@dataclass(frozen=True, eq=False)
class StereoCalibration:
    """A chessboard stereo calibration.

    Attributes:
        image_size: (width, height), pixels.
        medium: "air" or "water" (what the cameras looked through).
        board: the chessboard used.
        left, right: intrinsics of each camera.
        R_right_left: (3, 3) rotation, maps left-camera coordinates to right: X_r = R X_l + T.
        T_right_left: (3,) translation of that map, in the board's unit.
        rms_px: RMS reprojection error of the stereo solve, pixels.
        epipolar_rms_px: RMS vertical offset of matched corners after rectification, pixels.
        epipolar_mean_abs_px: mean absolute value of that offset, pixels.
        per_view_rms_px: name -> stereo RMS of each used view (left and right together), pixels.
        per_view_rms_left_px, per_view_rms_right_px: name -> RMS of each camera's own calibration.
        views_rejected: outlier views left out, in the order they were rejected.
        views_without_board: pairs where a camera did not see the whole board.
        coverage: "left" / "right" -> image coverage of the used views.
        rectification: the rectifying transforms.
        uncertainty: standard deviations and the expected range error.
        provenance: inputs, code version, argv, time (free-form JSON object).
        water_air_focal_ratio: mean fx/fy ratio against an air calibration of the same rig, or None.
    """

    image_size: tuple[int, int]
    medium: str
    board: ChessBoard
    left: CameraModel
    right: CameraModel
    R_right_left: np.ndarray
    T_right_left: np.ndarray
    rms_px: float
    epipolar_rms_px: float
    epipolar_mean_abs_px: float
    per_view_rms_px: dict[str, float]
    per_view_rms_left_px: dict[str, float]
    per_view_rms_right_px: dict[str, float]
    rejections: tuple[Rejection, ...]
    views_without_board: tuple[str, ...]
    coverage: dict[str, Coverage]
    rectification: Rectification
    uncertainty: Uncertainty
    provenance: dict[str, Any] = field(default_factory=dict)
    water_air_focal_ratio: float | None = None

    @property
    def baseline(self) -> float:
        """Distance between the optical centres, |T|, in the board's unit."""
        return float(np.linalg.norm(self.T_right_left))

    @property
    def views_used(self) -> tuple[str, ...]:
        """Names of the views the result comes from."""
        return tuple(self.per_view_rms_px)

    @property
    def views_rejected(self) -> tuple[str, ...]:
        """Names of the outlier views left out."""
        return tuple(r.name for r in self.rejections)

    def to_dict(self) -> dict[str, Any]:
        """The calibration JSON object (see ``docs/calibration.md``)."""
        return {
            "kind": "stereo",
            "model": "pinhole",
            "format_version": FORMAT_VERSION,
            "medium": self.medium,
            "image_size": list(self.image_size),
            "board": self.board.to_dict(),
            "left": self.left.to_dict(),
            "right": self.right.to_dict(),
            "R": self.R_right_left.tolist(),
            "T": self.T_right_left.ravel().tolist(),
            "baseline_m": self.baseline,
            "rms_px": self.rms_px,
            "epipolar_rms_px": self.epipolar_rms_px,
            "epipolar_mean_abs_px": self.epipolar_mean_abs_px,
            "views_used": len(self.per_view_rms_px),
            "views_used_names": list(self.views_used),
            "views_rejected": list(self.views_rejected),
            "rejections": [vars(r) for r in self.rejections],
            "views_without_board": list(self.views_without_board),
            "per_view_rms_px": dict(self.per_view_rms_px),
            "per_view_rms_left_px": dict(self.per_view_rms_left_px),
            "per_view_rms_right_px": dict(self.per_view_rms_right_px),
            "coverage": {side: c.to_dict() for side, c in self.coverage.items()},
            "rectification": self.rectification.to_dict(),
            "uncertainty": self.uncertainty.to_dict(),
            "water_air_focal_ratio": self.water_air_focal_ratio,
            "provenance": self.provenance,
        }

    def to_json(self, *, indent: int | None = 2) -> str:
        """The calibration JSON file's text."""
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> StereoCalibration:
        """Read a calibration JSON object.

        Raises:
            ValueError: not a pinhole stereo calibration, or a field is missing or malformed.
        """
        if not isinstance(data, dict) or data.get("kind") != "stereo":
            raise ValueError("not a stereo calibration (kind must be 'stereo')")
        if data.get("model") != "pinhole":
            raise ValueError(f"unsupported camera model {data.get('model')!r} (expected pinhole)")
        try:
            board = data["board"]
            R = np.asarray(data["R"], np.float64)
            T = np.asarray(data["T"], np.float64).ravel()
            if R.shape != (3, 3) or T.shape != (3,):
                raise ValueError("R must be 3x3 and T of length 3")
            return cls(
                image_size=(int(data["image_size"][0]), int(data["image_size"][1])),
                medium=str(data["medium"]),
                board=ChessBoard(int(board["cols"]), int(board["rows"]), float(board["square_m"])),
                left=CameraModel.from_dict(data["left"]),
                right=CameraModel.from_dict(data["right"]),
                R_right_left=R,
                T_right_left=T,
                rms_px=float(data["rms_px"]),
                epipolar_rms_px=float(data["epipolar_rms_px"]),
                epipolar_mean_abs_px=float(data["epipolar_mean_abs_px"]),
                per_view_rms_px={str(k): float(v) for k, v in data["per_view_rms_px"].items()},
                per_view_rms_left_px=_floats(data["per_view_rms_left_px"]),
                per_view_rms_right_px=_floats(data["per_view_rms_right_px"]),
                rejections=tuple(Rejection(**r) for r in data["rejections"]),
                views_without_board=tuple(data["views_without_board"]),
                coverage={
                    side: Coverage(**{**c, "low": tuple(c["low"])})
                    for side, c in data["coverage"].items()
                },
                rectification=Rectification.from_dict(data["rectification"]),
                uncertainty=Uncertainty.from_dict(data["uncertainty"]),
                provenance=dict(data.get("provenance") or {}),
                water_air_focal_ratio=data.get("water_air_focal_ratio"),
            )
        except (KeyError, TypeError, IndexError, AttributeError) as exc:
            raise ValueError(f"malformed stereo calibration: {type(exc).__name__} {exc}") from None

    @classmethod
    def from_json(cls, text: str) -> StereoCalibration:
        """Read the calibration JSON file's text (see ``from_dict``)."""
        return cls.from_dict(parse_json(text))


def _floats(data: dict[str, Any]) -> dict[str, float]:
    return {str(k): float(v) for k, v in data.items()}


@dataclass(frozen=True)
class FocalRatio:
    """Water / air focal length ratios (fx and fy averaged per camera, then both cameras)."""

    left: float
    right: float
    mean: float


def water_air_focal_ratio(water: StereoCalibration, air: StereoCalibration) -> FocalRatio:
    """How much longer the focal lengths of a water calibration are than in air (~1.33 expected).

    Raises:
        ValueError: the media are not water and air, or the image sizes differ.
    """
    if water.medium != "water" or air.medium != "air":
        raise ValueError(f"need a water and an air calibration, got {water.medium}, {air.medium}")
    if water.image_size != air.image_size:
        raise ValueError(f"image sizes differ: {water.image_size} vs {air.image_size}")

    def ratio(w: CameraModel, a: CameraModel) -> float:
        return float((w.K[0, 0] / a.K[0, 0] + w.K[1, 1] / a.K[1, 1]) / 2.0)

    left, right = ratio(water.left, air.left), ratio(water.right, air.right)
    mean = (left + right) / 2.0
    if not math.isfinite(mean):
        raise ValueError("focal lengths are not finite")
    return FocalRatio(left, right, mean)
