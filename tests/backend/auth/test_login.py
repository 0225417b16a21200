"""Log-in, tokens and their end, over real HTTP on the real app (127.0.0.1, a real store file)."""

from __future__ import annotations

import datetime
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from calib_store import audit
from calib_store.db import open_store
from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, add_user, login
from tests.backend.service_helpers import app_settings, running_app


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, Path]]:
    """One app for the tests that do not need their own (failures never rate-limited here).

    Users stay in its memory for an hour (``user_cache_s``), so each revocation below is
    immediate because the change was made through the service, not because an entry expired.

    Yields:
        Its base URL and its data directory.
    """
    settings = app_settings(
        tmp_path_factory.mktemp("login"),
        admin_password=ADMIN_PASSWORD,
        login_max_failures=10_000,
        user_cache_s=3600.0,
    )
    with running_app(settings) as url:
        yield url, settings.data_dir


@pytest.fixture
def client(served: tuple[str, Path]) -> Iterator[httpx.Client]:
    with httpx.Client(base_url=served[0], timeout=10) as http:
        yield http


def test_log_in_gives_a_bearer_token_for_one_shift(client: httpx.Client) -> None:
    response = client.post(
        "/api/auth/login", json={"username": "admin", "password": ADMIN_PASSWORD}
    )
    assert response.status_code == 200
    body = response.json()
    assert body["token_type"] == "bearer"
    assert body["user"] == {"name": "admin", "role": "admin"}
    expires_at = datetime.datetime.fromisoformat(body["expires_at"])
    left_h = (expires_at - datetime.datetime.now(datetime.UTC)).total_seconds() / 3600
    assert 11.9 < left_h <= 12.0
    me = client.get("/api/auth/me", headers={"Authorization": "Bearer " + body["access_token"]})
    assert me.json() == {"name": "admin", "role": "admin"}


@pytest.mark.parametrize(
    ("name", "password"), [("admin", "wrong-password"), ("nobody", ADMIN_PASSWORD)]
)
def test_a_wrong_password_or_name_is_401_with_one_message(
    client: httpx.Client, name: str, password: str
) -> None:
    response = client.post("/api/auth/login", json={"username": name, "password": password})
    assert response.status_code == 401
    assert response.json() == {"detail": "wrong user name or password"}
    assert response.headers["WWW-Authenticate"] == "Bearer"


@pytest.mark.parametrize(
    "headers",
    [{}, {"Authorization": "Bearer nonsense"}, {"Authorization": "Basic YWRtaW46eA=="}],
    ids=["none", "bad-token", "basic"],
)
def test_reads_need_a_valid_token(client: httpx.Client, headers: dict[str, str]) -> None:
    response = client.get("/api/auth/me", headers=headers)
    assert response.status_code == 401
    assert response.headers["content-type"] == "application/json"
    assert "detail" in response.json()


def test_log_ins_are_audited_without_the_password(
    client: httpx.Client, served: tuple[str, Path]
) -> None:
    data_dir = served[1]
    client.post("/api/auth/login", json={"username": "admin", "password": "audit-probe-pw"})
    login(client, "admin", ADMIN_PASSWORD)
    store = open_store(data_dir)
    try:
        with store.sessions() as session:
            lines = audit.entries(session, action_prefix="auth.")
            actions = [(e.who, e.action) for e in lines]
            assert ("admin", "auth.login_failed") in actions
            assert ("admin", "auth.login") in actions
            assert all("audit-probe-pw" not in repr(e.details) for e in lines)
            assert all(e.details.get("client") == "127.0.0.1" for e in lines)
    finally:
        store.close()


def test_a_disabled_user_is_out_at_once_and_back_with_a_new_password(client: httpx.Client) -> None:
    admin = login(client, "admin", ADMIN_PASSWORD)
    add_user(client, admin, "dora", "operator", "dora-password")
    dora = login(client, "dora", "dora-password")
    assert client.get("/api/auth/me", headers=dora).status_code == 200
    assert client.post("/api/users/dora/disable", headers=admin).json()["disabled"] is True
    refused = client.get("/api/auth/me", headers=dora)
    assert refused.status_code == 401
    assert "disabled" in refused.json()["detail"]
    again = client.post("/api/auth/login", json={"username": "dora", "password": "dora-password"})
    assert again.status_code == 401
    reset = client.put(
        "/api/users/dora/password", json={"password": "dora-again-pw"}, headers=admin
    )
    assert reset.json()["disabled"] is False
    assert client.get("/api/auth/me", headers=dora).status_code == 401  # the old token stays dead
    assert (
        client.get("/api/auth/me", headers=login(client, "dora", "dora-again-pw")).status_code
        == 200
    )


def test_changing_your_own_password_ends_your_older_tokens(client: httpx.Client) -> None:
    admin = login(client, "admin", ADMIN_PASSWORD)
    add_user(client, admin, "sam", "support", "sam-password")
    old = login(client, "sam", "sam-password")
    wrong = client.post(
        "/api/auth/password",
        json={"old_password": "not-it", "new_password": "sam-new-password"},
        headers=old,
    )
    assert wrong.status_code == 403
    changed = client.post(
        "/api/auth/password",
        json={"old_password": "sam-password", "new_password": "sam-new-password"},
        headers=old,
    )
    assert changed.status_code == 200
    assert client.get("/api/auth/me", headers=old).status_code == 401
    new = {"Authorization": "Bearer " + changed.json()["access_token"]}
    assert client.get("/api/auth/me", headers=new).json() == {"name": "sam", "role": "support"}
    short = client.post(
        "/api/auth/password",
        json={"old_password": "sam-new-password", "new_password": "short"},
        headers=new,
    )
    assert short.status_code == 422


def test_a_role_change_ends_the_users_tokens(client: httpx.Client) -> None:
    admin = login(client, "admin", ADMIN_PASSWORD)
    add_user(client, admin, "lena", "operator", "lena-password")
    lena = login(client, "lena", "lena-password")
    changed = client.put("/api/users/lena/role", json={"role": "lab"}, headers=admin)
    assert changed.json()["role"] == "lab"
    refused = client.get("/api/auth/me", headers=lena)
    assert refused.status_code == 401
    assert "role changed" in refused.json()["detail"]
    assert client.get("/api/auth/me", headers=login(client, "lena", "lena-password")).json() == {
        "name": "lena",
        "role": "lab",
    }


def test_users_routes_refuse_bad_input_and_keep_an_admin(client: httpx.Client) -> None:
    admin = login(client, "admin", ADMIN_PASSWORD)
    add_user(client, admin, "una", "lab", "una-password")
    users = client.get("/api/users", headers=admin).json()
    una = next(u for u in users if u["name"] == "una")
    assert (una["role"], una["disabled"]) == ("lab", False)
    assert "password_hash" not in una

    def create(body: dict[str, str]) -> int:
        return client.post("/api/users", json=body, headers=admin).status_code

    assert create({"name": "una", "role": "lab", "password": "another-pw"}) == 409
    shouted = client.post(
        "/api/users", json={"name": "UNA", "role": "lab", "password": "another-pw"}, headers=admin
    )
    assert shouted.status_code == 409  # one person, one name, whatever its case
    assert shouted.json()["detail"] == (
        "user 'UNA' differs from the existing user 'una' only by case: pick another name"
    )
    assert create({"name": "../x", "role": "lab", "password": "another-pw"}) == 422
    assert create({"name": "vic", "role": "boss", "password": "another-pw"}) == 422
    assert create({"name": "vic", "role": "lab", "password": "short"}) == 422
    assert client.post("/api/users/nobody/disable", headers=admin).status_code == 404
    last = client.post("/api/users/admin/disable", headers=admin)
    assert last.status_code == 409
    assert "last enabled admin" in last.json()["detail"]
    demote = client.put("/api/users/admin/role", json={"role": "lab"}, headers=admin)
    assert demote.status_code == 409


def test_the_users_list_says_each_users_newest_log_in(client: httpx.Client) -> None:
    admin = login(client, "admin", ADMIN_PASSWORD)
    add_user(client, admin, "wim", "support", "wim-password")

    def wim() -> dict[str, str | bool | None]:
        users = client.get("/api/users", headers=admin).json()
        found: dict[str, str | bool | None] = next(u for u in users if u["name"] == "wim")
        return found

    assert wim()["last_login_at"] is None  # made, never logged in
    before = datetime.datetime.now(datetime.UTC) - datetime.timedelta(seconds=1)
    login(client, "wim", "wim-password")
    first = wim()["last_login_at"]
    assert isinstance(first, str) and datetime.datetime.fromisoformat(first) >= before
    assert (
        client.post(
            "/api/auth/login", json={"username": "wim", "password": "wrong-password"}
        ).status_code
        == 401
    )
    assert wim()["last_login_at"] == first  # a failed log-in is no log-in
    login(client, "wim", "wim-password")
    second = wim()["last_login_at"]
    assert isinstance(second, str) and second > first
    # a change's answer carries it too
    changed = client.put("/api/users/wim/role", json={"role": "lab"}, headers=admin).json()
    assert changed["last_login_at"] == second
