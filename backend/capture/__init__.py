"""Capture sessions: grab pairs from the live source with corner detection and coverage."""
