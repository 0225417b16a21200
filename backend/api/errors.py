"""Error answers shared by every route: request-validation 422s that are always valid JSON.

FastAPI's own handler echoes each bad ``input`` back; a JSON number such as ``1e400`` is parsed
as ``inf``, which JSON cannot carry, so that 422 became a 500. Here non-finite numbers (and any
other value JSON cannot hold) are sent back as their text.

A route that refuses a value after validation raises ``invalid(...)``, so its 422 has the same
documented shape (a list of errors with ``loc`` and ``msg``). A 405 lists in ``Allow`` every
method of the path, not only those of the first route that matched it.
"""

from __future__ import annotations

import math
from typing import Any

from fastapi import Request
from fastapi.encoders import jsonable_encoder
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from fastapi.routing import iter_route_contexts
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match


def json_safe(value: Any) -> Any:
    """``value`` with every non-finite float and non-JSON object replaced by its ``str``."""
    if isinstance(value, float):
        return value if math.isfinite(value) else str(value)
    if value is None or isinstance(value, str | int):
        return value
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    return str(value)


async def validation_error_handler(request: Request, exc: Exception) -> JSONResponse:
    """The 422 of a request that fails validation: ``{"detail": [errors]}``, as FastAPI's."""
    errors = exc.errors() if isinstance(exc, RequestValidationError) else [{"msg": str(exc)}]
    return JSONResponse(status_code=422, content={"detail": jsonable_encoder(json_safe(errors))})


def invalid(location: str, name: str, message: str, *, value: Any = None) -> RequestValidationError:
    """A 422 for a ``location`` (``"query"``, ``"body"``, ...) field ``name`` refused by a route."""
    return RequestValidationError(
        [{"type": "value_error", "loc": (location, name), "msg": message, "input": value}]
    )


def _allowed_methods(request: Request) -> list[str]:
    """The methods of the path template(s) that match the request's path most closely.

    Of the templates that match (``/api/jobs/uploads`` matches ``/api/jobs/{job_id}`` too), those
    with the fewest parameters count: a literal path is what the client named.
    """
    by_template: dict[str, set[str]] = {}
    for context in iter_route_contexts(request.app.routes):
        if context.matches(request.scope)[0] is not Match.NONE:
            by_template.setdefault(str(context.path), set()).update(context.methods or ())
    if not by_template:
        return []
    fewest = min(template.count("{") for template in by_template)
    return sorted(
        {m for t, methods in by_template.items() if t.count("{") == fewest for m in methods}
    )


async def http_error_handler(request: Request, exc: Exception) -> Response:
    """FastAPI's answer to an ``HTTPException``; a 405's ``Allow`` names all the path's methods."""
    if not isinstance(exc, StarletteHTTPException):
        raise exc
    if exc.status_code == 405:
        methods = _allowed_methods(request)
        if methods:
            exc = StarletteHTTPException(405, exc.detail, headers={"Allow": ", ".join(methods)})
    return await http_exception_handler(request, exc)
