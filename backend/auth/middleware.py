"""Authentication and the role check of every request before its route, dependencies or body.

FastAPI parses a JSON or form body before it runs a route's dependencies, so route-level checks
alone would answer a stranger's malformed body with 422 instead of 401, and read an upload
before asking who sent it. This ASGI middleware answers 401 (JSON ``{"detail": ...}``,
``WWW-Authenticate: Bearer``) to every request without a valid token except the open ones
(``backend.auth.policy.is_open``), unknown paths included, and 403 to a state-changing request
from a role its route does not admit (``backend.auth.policy.change_rule``; a state-changing route
without a role check admits nobody). The user it found is left in the scope, so ``CurrentUser``
and the routes' own role checks (``require_role``, the same answer again) reuse it.

A request whose user is in memory (``backend.auth.usercache``) is checked on the event loop
without a thread hop or a database read; otherwise the user's row is read in a worker thread.
"""

from __future__ import annotations

import json

from fastapi.security.utils import get_authorization_scheme_param
from starlette.requests import HTTPConnection
from starlette.types import ASGIApp, Receive, Scope, Send

from backend.api.deps import USER_SCOPE_KEY, bearer_token
from backend.auth.authenticator import Authenticator
from backend.auth.identity import AuthError, AuthUser, forbidden, unauthenticated
from backend.auth.policy import change_rule, is_open


class AuthMiddleware:
    """Refuse requests without a valid token (401) unless they are open.

    Args:
        app: the ASGI application inside this middleware.
    """

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] in ("http", "websocket") and not is_open(scope):
            try:
                scope[USER_SCOPE_KEY] = await _authenticate(scope)
            except AuthError as exc:
                await _refuse(scope, receive, send, exc)
                return
        await self.app(scope, receive, send)


async def _authenticate(scope: Scope) -> AuthUser:
    conn = HTTPConnection(scope)
    scheme, credentials = get_authorization_scheme_param(conn.headers.get("Authorization"))
    token = bearer_token(conn, credentials if scheme.lower() == "bearer" else None)
    if token is None:
        raise unauthenticated("not authenticated: log in and send Authorization: Bearer TOKEN")
    state = scope["app"].state
    auth: Authenticator = state.auth
    user = await auth.user_for_request(state.store, token)
    rule = change_rule(scope)
    if rule is not None and rule.missing:
        raise AuthError(403, f"refused: {scope['method']} {rule.path} declares no role check")
    if rule is not None and rule.roles is not None and user.role not in rule.roles:
        raise forbidden(user, rule.roles)
    return user


async def _refuse(scope: Scope, receive: Receive, send: Send, error: AuthError) -> None:
    body = json.dumps({"detail": error.detail}).encode("utf-8")
    headers = [(b"content-type", b"application/json"), (b"content-length", b"%d" % len(body))]
    headers += [
        (k.lower().encode("latin-1"), v.encode("latin-1")) for k, v in error.headers.items()
    ]
    if scope["type"] == "http":
        await send({"type": "http.response.start", "status": error.status, "headers": headers})
        await send({"type": "http.response.body", "body": body})
        return
    await receive()  # websocket.connect
    if "websocket.http.response" in scope.get("extensions", {}):
        await send(
            {"type": "websocket.http.response.start", "status": error.status, "headers": headers}
        )
        await send({"type": "websocket.http.response.body", "body": body})
    else:
        await send({"type": "websocket.close", "code": 1008, "reason": error.detail[:120]})
