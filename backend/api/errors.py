"""Error answers shared by every route: request-validation 422s that are always valid JSON.

FastAPI's own handler echoes each bad ``input`` back; a JSON number such as ``1e400`` is parsed
as ``inf``, which JSON cannot carry, so that 422 became a 500. Here non-finite numbers (and any
other value JSON cannot hold) are sent back as their text.
"""

from __future__ import annotations

import math
from typing import Any

from fastapi import Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse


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
