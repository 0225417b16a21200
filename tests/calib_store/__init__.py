"""Tests of calib_store."""
