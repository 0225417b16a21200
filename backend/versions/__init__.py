"""Calibration versions: what ``vergecal store`` and ``/api/versions`` share."""
