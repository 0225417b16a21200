"""Log in and create users over HTTP, for the tests of the service."""

from __future__ import annotations

import httpx

ADMIN_PASSWORD = "first-admin-pw"
"""The first admin's password in these tests (``app_settings(..., admin_password=...)``)."""


def login(client: httpx.Client, name: str, password: str) -> dict[str, str]:
    """Headers carrying a fresh token of ``name`` (asserts the log-in worked)."""
    response = client.post("/api/auth/login", json={"username": name, "password": password})
    assert response.status_code == 200, response.text
    return {"Authorization": "Bearer " + response.json()["access_token"]}


def add_user(
    client: httpx.Client, admin: dict[str, str], name: str, role: str, password: str
) -> None:
    """Create a user through the admin route."""
    response = client.post(
        "/api/users", json={"name": name, "role": role, "password": password}, headers=admin
    )
    assert response.status_code == 201, response.text


def role_headers(client: httpx.Client) -> dict[str, dict[str, str]]:
    """A logged-in user of each role (named after it, password ``ROLE-password``), by role."""
    admin = login(client, "admin", ADMIN_PASSWORD)
    headers = {"admin": admin}
    for role in ("operator", "support", "lab"):
        add_user(client, admin, role, role, f"{role}-password")
        headers[role] = login(client, role, f"{role}-password")
    return headers
