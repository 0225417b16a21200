"""Steps of the dashboard's browser tests shared by every view's test module."""

from __future__ import annotations

from typing import Any

PATIENCE_MS = 60_000
"""How long to wait for the page to get somewhere (a hang guard, not a limit)."""


def log_in(page: Any, base: str, user: str, password: str) -> None:
    """Open the dashboard at ``base`` and log in (the log-in form's labels and button)."""
    page.goto(base + "/")
    page.get_by_label("User").fill(user)
    page.get_by_label("Password").fill(password)
    page.get_by_role("button", name="Log in").click()


def wait_for_live(page: Any) -> None:
    """Until the live view shows frames (every image set) and the top bar says connected."""
    for name in ("left", "right", "disparity"):
        page.wait_for_function(
            f"() => document.querySelector('[data-testid=live-{name}]')?.naturalWidth > 0"
        )
    page.wait_for_function(
        "() => document.querySelector('[data-testid=connection-state]')?.textContent"
        " === 'connected'"
    )
