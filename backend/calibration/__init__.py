"""Chessboard calibration: pure functions over numpy arrays that return frozen dataclasses.

``detect`` finds and caches corners, ``stereo`` solves, ``uncertainty`` says how sure the result
is, ``result`` holds ``StereoCalibration`` and its JSON file (``docs/calibration.md``);
``underwater`` turns an in-air calibration into an underwater one (``scale``, ``maris``).
"""

from backend.calibration.board import ChessBoard
from backend.calibration.detect import (
    CornerCache,
    Detection,
    DetectionError,
    DetectionSettings,
    PairDetection,
    cached_folder,
    detect_folder,
    detect_pairs,
    find_corners,
)
from backend.calibration.result import (
    FocalRatio,
    StereoCalibration,
    water_air_focal_ratio,
)
from backend.calibration.stereo import CalibrationError, SolveSettings, calibrate_stereo
from backend.calibration.underwater import (
    MarisResult,
    MarisSettings,
    UnderwaterError,
    refine_maris,
    scale_to_water,
)

__all__ = [
    "CalibrationError",
    "ChessBoard",
    "CornerCache",
    "Detection",
    "DetectionError",
    "DetectionSettings",
    "FocalRatio",
    "MarisResult",
    "MarisSettings",
    "PairDetection",
    "SolveSettings",
    "StereoCalibration",
    "UnderwaterError",
    "cached_folder",
    "calibrate_stereo",
    "detect_folder",
    "detect_pairs",
    "find_corners",
    "refine_maris",
    "scale_to_water",
    "water_air_focal_ratio",
]
