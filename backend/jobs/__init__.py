"""Calibration jobs: uploads of pairs folders, the runner and its worker processes.

Nothing is imported here, so ``python -m backend.jobs.worker`` runs the worker module itself.
"""
