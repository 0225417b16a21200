"""Stereo range measurement: calibration file, rectification, disparity (SGBM), measurement.

Pure functions over numpy arrays that return frozen dataclasses; no service, serial, viewer or
database imports, so a job, a test, the CLI or a notebook call them the same way.
"""

from backend.stereo.calib_file import CalibrationFileError, load_stereo_calibration
from backend.stereo.disparity import (
    DisparitySearch,
    SgbmSettings,
    compute_disparity,
    disparity_search,
)
from backend.stereo.measure import Measurement, MeasurementError, measure_pixel
from backend.stereo.model import CameraIntrinsics, StereoModel
from backend.stereo.rectify import Rectification, rectification, rectify_pair

__all__ = [
    "CalibrationFileError",
    "CameraIntrinsics",
    "DisparitySearch",
    "Measurement",
    "MeasurementError",
    "Rectification",
    "SgbmSettings",
    "StereoModel",
    "compute_disparity",
    "disparity_search",
    "load_stereo_calibration",
    "measure_pixel",
    "rectification",
    "rectify_pair",
]
