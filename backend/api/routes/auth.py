"""Log-in, the current user and a user's own password (``/api/auth``)."""

from __future__ import annotations

import datetime

from fastapi import APIRouter, HTTPException, Request
from pydantic import BaseModel, Field

from backend.api.deps import AuthenticatorDep, CurrentUser, StoreDep
from backend.auth.accounts import MIN_PASSWORD_CHARS
from backend.auth.authenticator import Login
from backend.auth.identity import AuthError

router = APIRouter(prefix="/api/auth", tags=["auth"])


class LoginRequest(BaseModel):
    """A user name and password."""

    username: str = Field(min_length=1, max_length=120)
    password: str = Field(min_length=1, max_length=1024)


class UserBrief(BaseModel):
    """Who a token stands for."""

    name: str
    role: str


class LoginPublic(BaseModel):
    """A bearer token for ``Authorization: Bearer ...`` (``?token=`` on WebSockets)."""

    access_token: str
    token_type: str = "bearer"
    expires_at: datetime.datetime
    user: UserBrief


class PasswordChange(BaseModel):
    """The caller's current password and the new one."""

    old_password: str = Field(min_length=1, max_length=1024)
    new_password: str = Field(min_length=MIN_PASSWORD_CHARS, max_length=1024)


@router.post("/login", responses={401: {}, 429: {}})
def login(
    body: LoginRequest, request: Request, store: StoreDep, auth: AuthenticatorDep
) -> LoginPublic:
    """Log in: a token valid for one shift (``VERGECAL_TOKEN_TTL_S``); rate-limited."""
    try:
        result = auth.login(store, body.username, body.password, client=_client(request))
    except AuthError as exc:
        raise HTTPException(exc.status, exc.detail, headers=exc.headers or None) from None
    return _public(result)


@router.get("/me")
def me(user: CurrentUser) -> UserBrief:
    """The user the token stands for."""
    return UserBrief(name=user.name, role=user.role)


@router.post("/password", responses={403: {}, 429: {}})
def change_password(
    body: PasswordChange,
    user: CurrentUser,
    request: Request,
    store: StoreDep,
    auth: AuthenticatorDep,
) -> LoginPublic:
    """Change your own password; older tokens end, a new one is returned."""
    try:
        result = auth.change_password(
            store, user, body.old_password, body.new_password, client=_client(request)
        )
    except AuthError as exc:
        raise HTTPException(exc.status, exc.detail, headers=exc.headers or None) from None
    return _public(result)


def _client(request: Request) -> str:
    return request.client.host if request.client else "unknown"


def _public(result: Login) -> LoginPublic:
    return LoginPublic(
        access_token=result.token,
        expires_at=result.expires_at,
        user=UserBrief(name=result.user.name, role=result.user.role),
    )
