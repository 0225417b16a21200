"""The policy read from real FastAPI routes: declared roles, self-service, and a route that
forgot its role check (admits nobody)."""

from __future__ import annotations

from typing import Any

import pytest
from fastapi import APIRouter, FastAPI

from backend.api.deps import CurrentUser, require_role
from backend.auth.policy import MISSING, ChangeRule, change_rule, policy_table


def _app() -> FastAPI:
    app = FastAPI()
    router = APIRouter(prefix="/api/things", dependencies=[require_role("lab")])

    @router.post("/{thing_id}/approve", dependencies=[require_role("lab", "operator")])
    def approve(thing_id: int) -> None: ...

    @router.get("")
    def things(user: CurrentUser) -> None: ...

    app.include_router(router)

    @app.post("/api/forgot")
    def forgot() -> None: ...

    @app.post("/api/auth/password")
    def own_password(user: CurrentUser) -> None: ...

    @app.get("/api/health")
    def health() -> None: ...

    return app


def _scope(app: FastAPI, method: str, path: str) -> dict[str, Any]:
    return {"type": "http", "method": method, "path": path, "root_path": "", "app": app}


def test_the_table_reads_roles_through_routers_and_flags_a_forgotten_check() -> None:
    table = {(r.method, r.path): r.access for r in policy_table(_app())}
    assert table[("POST", "/api/things/{thing_id}/approve")] == "admin, lab"  # both checks hold
    assert table[("GET", "/api/things")] == "admin, lab"
    assert table[("POST", "/api/forgot")] == MISSING
    assert table[("POST", "/api/auth/password")] == "self-service"
    assert table[("GET", "/api/health")] == "open"


@pytest.mark.parametrize(
    ("method", "path", "rule"),
    [
        (
            "POST",
            "/api/things/7/approve",
            ChangeRule("/api/things/{thing_id}/approve", frozenset({"admin", "lab"})),
        ),
        ("POST", "/api/forgot", ChangeRule("/api/forgot", frozenset(), missing=True)),
        ("POST", "/api/auth/password", ChangeRule("/api/auth/password", None)),
        ("GET", "/api/things", None),  # reads: any authenticated user
        ("POST", "/api/nowhere", None),  # no route: its 404 follows
        ("DELETE", "/api/forgot", None),  # no such method: its 405 follows
    ],
)
def test_a_state_changing_request_finds_its_rule_as_the_router_would(
    method: str, path: str, rule: ChangeRule | None
) -> None:
    assert change_rule(_scope(_app(), method, path)) == rule


def test_the_users_routes_know_every_role_of_the_store() -> None:
    from typing import get_args

    from backend.api.routes.users import Role
    from calib_store.models import ROLES

    assert get_args(Role) == ROLES
