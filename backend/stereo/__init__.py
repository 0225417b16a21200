"""Stereo range measurement: calibration file, rectification, disparity (SGBM), measurement.

Pure functions over numpy arrays that return frozen dataclasses; no service, serial, viewer or
database imports, so a job, a test, the CLI or a notebook call them the same way.
"""

from backend.stereo.calib_file import (
    CalibrationFileError,
    load_stereo_calibration,
    stereo_model_from_dict,
    stereo_model_to_dict,
)
from backend.stereo.disparity import (
    DisparitySearch,
    RectifiedDisparity,
    SgbmSettings,
    compute_disparity,
    disparity_search,
    rectified_disparity,
)
from backend.stereo.measure import Measurement, MeasurementError, measure_pixel
from backend.stereo.model import CameraIntrinsics, FlatPort, StereoModel
from backend.stereo.rectify import Rectification, rectification, rectify_pair
from backend.stereo.triangulate import (
    CloudPoints,
    closest_point_midpoints,
    points_from_disparity,
    triangulate_rectified,
)

__all__ = [
    "CalibrationFileError",
    "CameraIntrinsics",
    "CloudPoints",
    "DisparitySearch",
    "FlatPort",
    "Measurement",
    "MeasurementError",
    "Rectification",
    "RectifiedDisparity",
    "SgbmSettings",
    "StereoModel",
    "closest_point_midpoints",
    "compute_disparity",
    "disparity_search",
    "load_stereo_calibration",
    "measure_pixel",
    "points_from_disparity",
    "rectification",
    "rectified_disparity",
    "rectify_pair",
    "stereo_model_from_dict",
    "stereo_model_to_dict",
    "triangulate_rectified",
]
