"""The roles and who may do what: the policy every route follows.

- ``support``: reads everything, changes nothing.
- ``operator``: the rig, capture sessions, calibration jobs, dives.
- ``lab``: calibration versions (approve, activate, roll back, retire, import).
- ``admin``: users; and, by choice, everything else too (an admin could give itself any role
  anyway, so refusing it would only add a detour, and on first start the admin is the only user).

Reads need any authenticated user; the open routes (``backend.auth.policy.OPEN_PATHS``) need none.
"""

from __future__ import annotations

from calib_store.models import ROLES

ADMIN = "admin"
"""The role that manages users and may do everything."""

OPERATOR = "operator"
SUPPORT = "support"
LAB = "lab"


def allowed_roles(*roles: str) -> frozenset[str]:
    """The roles that pass a check for ``roles``: those, plus ``admin``.

    Raises:
        ValueError: no role given, or a role that does not exist (a typo in a route).
    """
    if not roles:
        raise ValueError("name at least one role")
    unknown = set(roles) - set(ROLES)
    if unknown:
        raise ValueError(f"unknown role(s) {sorted(unknown)}: roles are {', '.join(ROLES)}")
    return frozenset(roles) | {ADMIN}
