"""Calibration jobs: uploads of pairs folders, the runner and its worker processes, and the job
kinds (stereo, verged model, underwater, distance curve: ``backend.jobs.kinds``).

Nothing is imported here, so ``python -m backend.jobs.worker`` runs the worker module itself.
"""
