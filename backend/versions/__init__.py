"""Calibration versions: what ``vergecal store`` and ``/api/versions`` share.

The names here are cheap to import (the CLI parses its arguments with them before it loads the
store); ``backend.versions.operations`` holds the operations.
"""

DEFAULT_RIG = "default"
"""The rig of a version imported without one (and without a parent)."""
FORMATS = ("opencv", "ros", "kalibr", "json")
"""Export and import formats (opencv, ros, kalibr: stereo only)."""
KINDS = ("intrinsics", "stereo", "verged_model", "underwater", "distance_curve")
"""The store's kinds of version."""
METHODS = ("chessboard", "scale", "maris", "refractive", "verged_prediction", "imported")
"""How a stereo version was made (``calib_store.calibration.calibration_method``)."""
STATES = ("draft", "approved", "active", "retired")
"""A version's states."""
