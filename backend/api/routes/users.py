"""Users and their roles (``/api/users``, admin only)."""

from __future__ import annotations

import datetime
from collections.abc import Callable
from typing import Literal

from fastapi import APIRouter, HTTPException, Path
from pydantic import BaseModel, Field

from backend.api.deps import AdminUser, StoreDep, require_role
from backend.auth import accounts
from backend.auth.identity import AuthError
from backend.auth.roles import ADMIN
from calib_store.db import Store
from calib_store.models import User
from calib_store.users import is_disabled

router = APIRouter(prefix="/api/users", tags=["users"], dependencies=[require_role(ADMIN)])

Role = Literal["operator", "support", "lab", "admin"]
"""The roles of ``calib_store.models.ROLES``."""

UserName = Path(pattern=accounts.NAME_PATTERN, description="user name")


class UserPublic(BaseModel):
    """A user as the admin sees it (never a password or hash)."""

    name: str
    role: str
    disabled: bool
    created_at: datetime.datetime
    last_login_at: datetime.datetime | None = Field(
        None, description="the newest successful log-in (from the audit log); null: never"
    )


class UserCreate(BaseModel):
    """A new user."""

    name: str = Field(pattern=accounts.NAME_PATTERN)
    role: Role
    password: str = Field(min_length=accounts.MIN_PASSWORD_CHARS, max_length=1024)


class RoleChange(BaseModel):
    """A new role."""

    role: Role


class PasswordReset(BaseModel):
    """A new password set by an admin (it also enables a disabled user)."""

    password: str = Field(min_length=accounts.MIN_PASSWORD_CHARS, max_length=1024)


@router.get("")
def list_users(store: StoreDep) -> list[UserPublic]:
    """Every user, by name, with their newest log-in."""
    logins = accounts.last_logins(store)
    return [_public(u, logins.get(u.name)) for u in accounts.list_accounts(store)]


@router.post("", status_code=201, responses={409: {}})
def create_user(body: UserCreate, store: StoreDep, admin: AdminUser) -> UserPublic:
    """Create a user with a role and a password."""
    return _call(
        store,
        lambda: accounts.create_account(store, body.name, body.role, body.password, by=admin.name),
    )


@router.put("/{name}/role", responses={404: {}, 409: {}})
def change_role(
    body: RoleChange, store: StoreDep, admin: AdminUser, name: str = UserName
) -> UserPublic:
    """Change a user's role (the user logs in again)."""
    return _call(store, lambda: accounts.change_role(store, name, body.role, by=admin.name))


@router.put("/{name}/password", responses={404: {}})
def reset_password(
    body: PasswordReset, store: StoreDep, admin: AdminUser, name: str = UserName
) -> UserPublic:
    """Reset a user's password (enables a disabled user; older tokens end)."""
    return _call(store, lambda: accounts.reset_password(store, name, body.password, by=admin.name))


@router.post("/{name}/disable", responses={404: {}, 409: {}})
def disable_user(store: StoreDep, admin: AdminUser, name: str = UserName) -> UserPublic:
    """Disable a user: no log-in, every token of theirs ends now."""
    return _call(store, lambda: accounts.disable_account(store, name, by=admin.name))


def _call(store: Store, change: Callable[[], User]) -> UserPublic:
    try:
        user = change()
    except AuthError as exc:
        raise HTTPException(exc.status, exc.detail) from None
    return _public(user, accounts.last_logins(store, [user.name]).get(user.name))


def _public(user: User, last_login_at: datetime.datetime | None) -> UserPublic:
    return UserPublic(
        name=user.name,
        role=user.role,
        disabled=is_disabled(user),
        created_at=user.created_at,
        last_login_at=last_login_at,
    )
