"""Errors of the rig control service; each carries the HTTP status a route answers with."""

from __future__ import annotations


class RigError(Exception):
    """Base of the rig control errors: ``status_code`` is the HTTP answer, message the detail."""

    status_code = 500


class RigInputError(RigError):
    """The request cannot be carried out as given (e.g. a target outside the soft limits)."""

    status_code = 422


class RigConflictError(RigError):
    """The controller refuses in its present state (``SHUTDOWN``, latched until it is reset)."""

    status_code = 409


class RigUnavailableError(RigError):
    """The canister controller is not connected or does not answer."""

    status_code = 503
