"""Rig control: the steppers as the service drives them (``RigService``), validated, audited, and
auto-verge (the verge position the calibration data recommends for a distance)."""

from backend.rig.errors import RigConflictError, RigError, RigInputError, RigUnavailableError
from backend.rig.service import RigService

__all__ = ["RigConflictError", "RigError", "RigInputError", "RigService", "RigUnavailableError"]
