"""The app with users and calibration versions for the rig route tests, and their log-ins."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx

from calib_store import audit, users, versions
from calib_store.db import open_store
from tests.backend.rig.docs import stereo_at

PASSWORD = "a long test password"
USERS = {"op": "operator", "sup": "support", "lab1": "lab", "adm": "admin"}
TIMEOUT_S = 30.0
POLL_S = 0.02


def wait_until(predicate: Callable[[], bool], what: str, timeout_s: float = 20.0) -> None:
    """Poll ``predicate`` until it holds; fail naming ``what`` after ``timeout_s`` seconds."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(POLL_S)


def seed_store(data_dir: Path, *, rig: str = "default") -> dict[str, int]:
    """The users of ``USERS`` and three water stereo versions of ``rig``.

    Returns:
        Version ids: ``active_0`` (S=0, active), ``approved_m2`` (S=-2) and ``approved_m4``
        (S=-4), both approved; 1-sigma range errors 0.5/1.0, 0.3/0.6 and 0.2/0.9 % at 1/2 m.
    """
    store = open_store(data_dir)
    try:
        with store.transaction() as session:
            for name, role in USERS.items():
                users.add_user(session, name, role, PASSWORD, by="test")
            ids = {}
            for key, steps, percents in (
                ("active_0", 0, {1.0: 0.5, 2.0: 1.0}),
                ("approved_m2", -2, {1.0: 0.3, 2.0: 0.6}),
                ("approved_m4", -4, {1.0: 0.2, 2.0: 0.9}),
            ):
                doc = stereo_at(steps, percents, yaw_slop_deg=0.4)
                v = versions.save_version(
                    session, rig, "stereo", "water", doc, created_by="test", verge_steps=steps
                )
                versions.approve(session, v, by="test")
                ids[key] = v.id
            versions.activate(session, ids["active_0"], by="test")
    finally:
        store.close()
    return ids


def headers(base: str, name: str) -> dict[str, str]:
    """``Authorization`` for user ``name`` (logged in with ``PASSWORD``)."""
    response = httpx.post(
        base + "/api/auth/login", json={"username": name, "password": PASSWORD}, timeout=TIMEOUT_S
    )
    response.raise_for_status()
    return {"Authorization": f"Bearer {response.json()['access_token']}"}


def rig_audit(data_dir: Path) -> list[dict[str, Any]]:
    """The ``stepper.*`` audit lines (rig control), oldest first: who, action, details."""
    store = open_store(data_dir, migrate=False)
    try:
        with store.sessions() as session:
            found = audit.entries(session, action_prefix="stepper.")
            return [{"who": e.who, "action": e.action, **e.details} for e in reversed(found)]
    finally:
        store.close()
