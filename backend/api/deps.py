"""Dependencies shared by the routes (``Annotated`` aliases, as in the FastAPI template).

They are ``async def`` because they never block: FastAPI runs a plain ``def`` dependency in a
worker thread, one hop per dependency per request, each waiting for the GIL behind the rig's
threads (``docs/service.md``, Performance). A dependency that reads the store stays ``def``.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import Depends, HTTPException, Request, WebSocketException, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from starlette.requests import HTTPConnection

from backend.auth.authenticator import Authenticator
from backend.auth.identity import AuthError, AuthUser, forbidden, unauthenticated
from backend.auth.roles import ADMIN, LAB, OPERATOR, allowed_roles
from backend.config import Settings
from backend.rig.service import RigService
from backend.runtime import RigRuntime
from calib_store.db import Store


async def get_runtime(request: Request) -> RigRuntime:
    """The rig runtime started by the application's lifespan."""
    runtime: RigRuntime = request.app.state.runtime
    return runtime


RuntimeDep = Annotated[RigRuntime, Depends(get_runtime)]


async def get_store(request: Request) -> Store:
    """The calibration store opened by the application's lifespan."""
    store: Store = request.app.state.store
    return store


StoreDep = Annotated[Store, Depends(get_store)]


async def get_settings(request: Request) -> Settings:
    """The settings the application was created with."""
    settings: Settings = request.app.state.settings
    return settings


SettingsDep = Annotated[Settings, Depends(get_settings)]


async def get_rig_service(request: Request) -> RigService:
    """The rig control service started by the application's lifespan."""
    service: RigService = request.app.state.rig
    return service


RigServiceDep = Annotated[RigService, Depends(get_rig_service)]


# --- authentication and roles (backend/auth; policy in backend/auth/roles.py) ---

USER_SCOPE_KEY = "vergecal.user"
"""ASGI scope key where ``backend.auth.middleware`` leaves the user it authenticated."""

_bearer = HTTPBearer(auto_error=False, description="a token from POST /api/auth/login")


async def get_authenticator(conn: HTTPConnection) -> Authenticator:
    """The authenticator set up by the application's lifespan."""
    auth: Authenticator = conn.app.state.auth
    return auth


AuthenticatorDep = Annotated[Authenticator, Depends(get_authenticator)]


async def get_current_user(
    conn: HTTPConnection,
    auth: AuthenticatorDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> AuthUser:
    """The authenticated user: ``Authorization: Bearer TOKEN``, or ``?token=`` on a WebSocket.

    Raises:
        HTTPException: 401 without a valid token (WebSocket: close code 1008).
    """
    cached = conn.scope.get(USER_SCOPE_KEY)
    if isinstance(cached, AuthUser):
        return cached
    token = bearer_token(conn, credentials.credentials if credentials else None)
    try:
        if token is None:
            raise unauthenticated("not authenticated: log in and send Authorization: Bearer TOKEN")
        user = await auth.user_for_request(conn.app.state.store, token)
    except AuthError as exc:
        raise _refusal(conn, exc) from None
    conn.scope[USER_SCOPE_KEY] = user
    return user


CurrentUser = Annotated[AuthUser, Depends(get_current_user)]
"""Any authenticated user (every role may read)."""


def bearer_token(conn: HTTPConnection, header_token: str | None = None) -> str | None:
    """The token of a request: the ``Authorization: Bearer`` header, or on a WebSocket (where a
    browser cannot set headers) the ``token`` query parameter."""
    if header_token:
        return header_token
    if conn.scope["type"] == "websocket":
        return conn.query_params.get("token") or None
    return None


class RoleCheck:
    """A dependency that passes users whose role is in ``allowed`` (``require_role``)."""

    def __init__(self, allowed: frozenset[str]) -> None:
        self.allowed = allowed

    async def __call__(self, conn: HTTPConnection, user: CurrentUser) -> AuthUser:
        """``user`` when allowed; else 403 (WebSocket: close code 1008)."""
        if user.role not in self.allowed:
            raise _refusal(conn, forbidden(user, self.allowed))
        return user

    def __repr__(self) -> str:
        return f"RoleCheck({sorted(self.allowed)})"


def require_role(*roles: str) -> Any:
    """A dependency admitting ``roles`` (and admin), for ``dependencies=[...]`` or a parameter.

        @router.post("/move", dependencies=[require_role("operator")])
        def move(...): ...

        def move(user: Annotated[AuthUser, require_role("operator")]): ...

    Raises:
        ValueError: an unknown role name (at import time of the route module).
    """
    return Depends(RoleCheck(allowed_roles(*roles)))


OperatorUser = Annotated[AuthUser, require_role(OPERATOR)]
"""An operator (or admin): rig, capture, jobs."""

LabUser = Annotated[AuthUser, require_role(LAB)]
"""Lab staff (or admin): approve, activate, roll back, retire versions."""

AdminUser = Annotated[AuthUser, require_role(ADMIN)]
"""An admin: users."""


def _refusal(conn: HTTPConnection, error: AuthError) -> Exception:
    if conn.scope["type"] == "websocket":
        return WebSocketException(status.WS_1008_POLICY_VIOLATION, error.detail)
    return HTTPException(error.status, error.detail, headers=error.headers or None)
