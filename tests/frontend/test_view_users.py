"""The Users view and the own-password form in headless Chromium against the shared app
(``conftest.py``): the admin creates a user in the page, that user (another context) changes
their own password from the top bar's user menu and logs in with the new one; the admin disables
them and their next request goes back to the log-in; a reset enables them again, a role change
shows; the only enabled admin cannot disable itself (the server's line); operator, lab and
support see no Users link and ``#/users`` says admins only. Screenshots: ``dashboard-users``,
``dashboard-users-disable``, ``dashboard-users-account``, ``dashboard-users-disabled-session``,
``dashboard-users-last-admin``, ``dashboard-users-admin-phone``,
``dashboard-users-support-phone``.
"""

from __future__ import annotations

import uuid
from typing import Any

import httpx
import pytest

from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, login
from tests.frontend.browser import DESKTOP, PHONE, screenshot
from tests.frontend.pages import PATIENCE_MS, log_in, open_view

pytestmark = pytest.mark.slow


def _context_page(browser: Any, viewport: dict[str, int]) -> tuple[Any, Any]:
    context = browser.new_context(viewport=viewport)
    page = context.new_page()
    page.set_default_timeout(PATIENCE_MS)
    return context, page


def _users(base: str) -> list[dict[str, Any]]:
    with httpx.Client(base_url=base, timeout=60) as client:
        admin = login(client, "admin", ADMIN_PASSWORD)
        answer = client.get("/api/users", headers=admin)
        assert answer.status_code == 200, answer.text
        users: list[dict[str, Any]] = answer.json()
        return users


def _can_log_in(base: str, name: str, password: str) -> int:
    with httpx.Client(base_url=base, timeout=60) as client:
        return client.post(
            "/api/auth/login", json={"username": name, "password": password}
        ).status_code


def test_an_admin_manages_a_user_who_changes_their_own_password(
    page: Any, browser: Any, base: str
) -> None:
    name = f"diver-{uuid.uuid4().hex[:6]}"
    first, second, third = "first-pass-1", "second-pass-2", "third-pass-3"

    log_in(page, base, "admin", ADMIN_PASSWORD)
    page.get_by_test_id("view-live").wait_for()
    open_view(page, "users")
    page.get_by_test_id("user-admin").wait_for()
    assert "(you)" in page.get_by_test_id("user-admin").inner_text()

    # create: a short password is refused in the page (nothing sent), then the user is made
    form = page.get_by_test_id("user-create-form")
    assert "at least 8 characters" in form.inner_text()
    form.locator("input[name=new-name]").fill(name)
    form.locator("select[name=new-role]").select_option("operator")
    form.locator("input[name=new-user-password]").fill("short")
    form.locator("input[name=new-user-repeat]").fill("short")
    page.locator("[data-control=user-create]").click()
    status = page.get_by_test_id("user-create-status")
    assert status.inner_text() == "the password needs at least 8 characters (5 typed)"
    assert name not in {u["name"] for u in _users(base)}
    form.locator("input[name=new-user-password]").fill(first)
    form.locator("input[name=new-user-repeat]").fill(first)
    page.locator("[data-control=user-create]").click()
    status.filter(has_text=f"user {name} created (operator)").wait_for()
    row = page.get_by_test_id(f"user-{name}")
    row.wait_for()
    assert row.get_by_test_id("user-role").inner_text() == "operator"
    assert row.get_by_test_id("user-state").inner_text() == "enabled"
    times = row.get_by_test_id("user-times")
    assert times.inner_text().startswith("created 20") and "never logged in" in times.inner_text()
    made = {u["name"]: u for u in _users(base)}[name]
    assert made["role"] == "operator" and made["disabled"] is False
    assert made["last_login_at"] is None
    screenshot(page, "dashboard-users")
    # the New user form and the Account panel (in the page, hidden) name their fields apart
    fields = page.locator("input[type=password]").evaluate_all(
        "els => els.map(e => [e.name, e.id, e.autocomplete])"
    )
    names = [f[0] for f in fields]
    assert len(set(names)) == len(names) and all(f[0] == f[1] for f in fields), fields
    assert {f[0]: f[2] for f in fields if not f[0].startswith("reset-")} == {
        "new-user-password": "new-password",
        "new-user-repeat": "new-password",
        "my-old-password": "current-password",
        "my-new-password": "new-password",
        "my-repeat-password": "new-password",
    }

    # the new user, in a context of their own, changes their own password from the user menu
    user_context, user_page = _context_page(browser, DESKTOP)
    try:
        log_in(user_page, base, name, first)
        user_page.get_by_test_id("view-live").wait_for()
        assert user_page.locator("nav a[data-view=users]").count() == 0
        user_page.get_by_test_id("who").click()
        account = user_page.get_by_test_id("account-panel")
        account.wait_for()
        pw = user_page.get_by_test_id("password-form")
        pw_status = user_page.get_by_test_id("password-status")
        pw.locator("input[name=my-old-password]").fill(first)
        pw.locator("input[name=my-new-password]").fill(second)
        pw.locator("input[name=my-repeat-password]").fill(second + "x")
        user_page.get_by_test_id("password-change").click()
        assert pw_status.inner_text() == (
            "the new password and its repeat differ: type the same twice"
        )
        pw.locator("input[name=my-old-password]").fill("not-my-password")  # one failed attempt
        pw.locator("input[name=my-repeat-password]").fill(second)
        user_page.get_by_test_id("password-change").click()
        pw_status.filter(has_text="the old password is wrong").wait_for()
        pw.locator("input[name=my-old-password]").fill(first)
        user_page.get_by_test_id("password-change").click()
        pw_status.filter(has_text="password changed").wait_for()
        screenshot(user_page, "dashboard-users-account")
        # the tab keeps working on the new token (the old one ended)
        user_page.keyboard.press("Escape")
        assert account.is_hidden()
        open_view(user_page, "rig")
        user_page.get_by_test_id("rig-state").wait_for()
        assert user_page.get_by_test_id("login-form").count() == 0
        user_page.get_by_test_id("logout").click()
        log_in(user_page, base, name, second)
        user_page.get_by_test_id("view-live").wait_for()
        assert _can_log_in(base, name, first) == 401  # the second failed attempt

        # the admin disables them: a confirm naming the user, then the pill says so
        row.locator("[data-control=user-disable]").click()
        confirm = page.get_by_test_id(f"user-confirm-{name}")
        assert f"Disable {name}? Their log-in stops" in confirm.inner_text()
        screenshot(page, "dashboard-users-disable")
        confirm.locator("[data-control=user-disable-confirm]").click()
        page.get_by_test_id("users-status").filter(has_text=f"{name} disabled").wait_for()
        row.get_by_test_id("user-state").filter(has_text="disabled").wait_for()
        last = {u["name"]: u for u in _users(base)}[name]["last_login_at"]
        assert last is not None  # the list was read again: it has their log-ins now
        assert f"last log-in {last[:10]} {last[11:16]} UTC" in times.inner_text()
        # ... and the user's next request is refused: back to the log-in, saying why
        user_page.evaluate("location.hash = '#/rig'")  # reads /api/rig/state (if not already out)
        error = user_page.get_by_test_id("login-error")
        error.filter(has_text="session ended").wait_for()
        assert "log in again" in error.inner_text()
        screenshot(user_page, "dashboard-users-disabled-session")
    finally:
        user_context.close()
    assert _can_log_in(base, name, second) == 401

    # a reset enables them again with a new password; a role change shows in the row
    row.locator("[data-control=user-reset]").filter(has_text="Enable with a new password").click()
    reset = page.get_by_test_id(f"user-reset-{name}")
    reset.locator(f"input[name=reset-{name}]").fill(third)
    reset.locator(f"input[name=reset-again-{name}]").fill(third)
    reset.locator("[data-control=user-reset-send]").click()
    page.get_by_test_id("users-status").filter(has_text="enabled again").wait_for()
    row.get_by_test_id("user-state").filter(has_text="enabled").wait_for()
    assert _can_log_in(base, name, third) == 200
    row.locator(f"select[name=role-{name}]").select_option("support")
    row.locator("[data-control=user-role]").click()
    page.get_by_test_id("users-status").filter(has_text=f"{name} is now support").wait_for()
    row.get_by_test_id("user-role").filter(has_text="support").wait_for()
    assert {u["name"]: u for u in _users(base)}[name]["role"] == "support"

    # the only enabled admin cannot lock itself out: the server's one line (only when it IS
    # the only one: disabling the shared app's admin would end every other test's log-in)
    admins = [u for u in _users(base) if u["role"] == "admin" and not u["disabled"]]
    if [u["name"] for u in admins] == ["admin"]:
        me = page.get_by_test_id("user-admin")
        me.locator("[data-control=user-disable]").click()
        confirm = page.get_by_test_id("user-confirm-admin")
        assert "That is you" in confirm.inner_text()
        assert "the only enabled admin" in confirm.inner_text()
        confirm.locator("[data-control=user-disable-confirm]").click()
        me.get_by_test_id("user-status-admin").filter(
            has_text="it is the last enabled admin"
        ).wait_for()
        screenshot(page, "dashboard-users-last-admin")
        assert not {u["name"]: u for u in _users(base)}["admin"]["disabled"]
    page.set_viewport_size(PHONE)
    page.get_by_test_id("users-count").evaluate("e => e.scrollIntoView()")  # the rows, not the form
    screenshot(page, "dashboard-users-admin-phone")


@pytest.mark.parametrize("role", ["operator", "lab", "support"])
def test_other_roles_do_not_see_the_users_view(browser: Any, base: str, role: str) -> None:
    context, page = _context_page(browser, PHONE if role == "support" else DESKTOP)
    try:
        log_in(page, base, role, f"{role}-password")
        page.get_by_test_id("view-live").wait_for()
        assert page.locator("nav a[data-view=live]").count() == 1
        assert page.locator("nav a[data-view=users]").count() == 0
        page.goto(base + "/#/users")
        line = page.get_by_test_id("users-admins-only")
        line.wait_for()
        assert line.inner_text() == f"Users: admins only. You are logged in as {role}."
        assert page.get_by_test_id("user-create-form").count() == 0
        assert page.locator("main [data-control]").count() == 0
        # the own-password form is there for every role
        page.get_by_test_id("who").click()
        page.get_by_test_id("password-form").wait_for()
        if role == "support":
            screenshot(page, "dashboard-users-support-phone")
    finally:
        context.close()
