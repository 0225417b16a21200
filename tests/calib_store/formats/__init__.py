"""Tests of calib_store.formats."""
