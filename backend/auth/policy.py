"""Which requests need no token, and which roles each route admits.

The policy (details in ``backend/auth/roles.py`` and ``docs/service.md``):

- open (no token): the paths in ``OPEN_PATHS`` and files under a ``StaticFiles`` mount;
- every other request needs a valid token (``backend.auth.middleware`` refuses it with 401
  before the route or its body is looked at, unknown paths included);
- reads admit every role; a state-changing route (POST, PUT, PATCH, DELETE) declares its roles
  with ``require_role(...)``, except the self-service routes in ``SELF_SERVICE``.

``tests/backend/test_route_roles.py`` walks every route of the app against this.
"""

from __future__ import annotations

from dataclasses import dataclass

from fastapi import FastAPI
from fastapi.dependencies.models import Dependant
from fastapi.routing import APIRoute, APIWebSocketRoute, iter_route_contexts
from starlette.routing import Match, Mount
from starlette.staticfiles import StaticFiles
from starlette.types import Scope

from backend.api.deps import RoleCheck

OPEN_PATHS = frozenset(
    {
        "/",  # the dashboard page (it logs in itself)
        "/api/health",
        "/api/auth/login",
        "/openapi.json",
        "/docs",
        "/docs/oauth2-redirect",
        "/redoc",
    }
)
"""Paths that answer without a token."""

SELF_SERVICE = frozenset({("POST", "/api/auth/password")})
"""State-changing routes every authenticated user may call: they change the caller's own account."""

STATE_CHANGING = frozenset({"POST", "PUT", "PATCH", "DELETE"})


def request_path(scope: Scope) -> str:
    """The path of a request inside the application (without its ``root_path``)."""
    path: str = scope["path"]
    root: str = scope.get("root_path", "")
    return path[len(root) :] if root and path.startswith(root) else path


def is_open(scope: Scope) -> bool:
    """True when the request of ``scope`` needs no token (an open path or a static file)."""
    path = request_path(scope)
    if path in OPEN_PATHS:
        return True
    for route in scope["app"].router.routes:
        if isinstance(route, Mount) and isinstance(route.app, StaticFiles):
            if path.startswith(route.path + "/"):
                return True
    return False


@dataclass(frozen=True)
class PolicyRow:
    """Who may call one method of one route.

    Attributes:
        method: HTTP method (``WS`` for a WebSocket).
        path: the route's path template.
        access: ``open``, ``any user``, ``self-service``, the admitted roles (``admin, lab``),
            or ``MISSING`` for a state-changing route without a role check (a bug).
    """

    method: str
    path: str
    access: str


MISSING = "MISSING"


def policy_table(app: FastAPI) -> list[PolicyRow]:
    """The policy of every route of ``app`` (the table of ``docs/service.md``)."""
    rows = []
    for context in iter_route_contexts(app.routes):
        route = context.original_route
        path = str(context.path)
        if isinstance(route, APIWebSocketRoute):
            methods = ["WS"]
        elif isinstance(route, APIRoute):
            methods = sorted(context.methods or ())
        else:
            methods = sorted(set(getattr(route, "methods", None) or ()) - {"HEAD"})
        dependant = getattr(context, "dependant", None)
        roles = declared_roles(dependant) if isinstance(dependant, Dependant) else None
        for method in methods:
            rows.append(PolicyRow(method, path, _access(method, path, roles)))
    return rows


@dataclass(frozen=True)
class ChangeRule:
    """Who may send a state-changing request to one route.

    Attributes:
        path: the route's path template.
        roles: the roles admitted; None: every authenticated user (self-service).
        missing: the route declares no role check (so nobody is admitted).
    """

    path: str
    roles: frozenset[str] | None
    missing: bool = False


def change_rule(scope: Scope) -> ChangeRule | None:
    """The rule of the route a state-changing HTTP request is for, found as the router would.

    Lets ``backend.auth.middleware`` answer 403 before FastAPI parses the body (a malformed body
    or an upload from the wrong role is refused unread).

    Returns:
        The rule; None for a read, a WebSocket, an open route, or a path no route matches (its
        404/405 follows).
    """
    method = scope.get("method")
    if scope["type"] != "http" or method not in STATE_CHANGING:
        return None
    for context in iter_route_contexts(scope["app"].routes):
        match, _ = context.matches(scope)
        if match is not Match.FULL:
            continue
        path = str(context.path)
        if path in OPEN_PATHS:
            return None
        dependant = getattr(context, "dependant", None)
        roles = declared_roles(dependant) if isinstance(dependant, Dependant) else None
        if roles is not None:
            return ChangeRule(path, roles)
        if (method, path) in SELF_SERVICE:
            return ChangeRule(path, None)
        return ChangeRule(path, frozenset(), missing=True)
    return None


def _access(method: str, path: str, roles: frozenset[str] | None) -> str:
    if path in OPEN_PATHS:
        return "open"
    if roles is not None:
        return ", ".join(sorted(roles))
    if (method, path) in SELF_SERVICE:
        return "self-service"
    if method in STATE_CHANGING:
        return MISSING
    return "any user"


def declared_roles(dependant: Dependant) -> frozenset[str] | None:
    """The roles the ``require_role`` checks in a route's dependency tree admit together.

    Returns:
        The roles, or None when the route has no role check.
    """
    checks = [d.call for d in _tree(dependant) if isinstance(d.call, RoleCheck)]
    if not checks:
        return None
    return frozenset.intersection(*(c.allowed for c in checks))


def _tree(dependant: Dependant) -> list[Dependant]:
    found = []
    for sub in dependant.dependencies:
        found.append(sub)
        found.extend(_tree(sub))
    return found
