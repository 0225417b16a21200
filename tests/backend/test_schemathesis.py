"""Schemathesis against the real service's ``/openapi.json``, over real HTTP on 127.0.0.1.

Every operation of the document is called with generated requests (valid ones, and malformed
ones from Schemathesis' negative and coverage phases):

- as the first admin (who passes every role check), checked for no server error (5xx), status
  codes, content types and bodies that conform to the document, and malformed input refused
  with a 4xx;
- without a token: every route but the open ones answers 401, and no answer is a 5xx.

The number of examples per operation is small (``MAX_EXAMPLES``) so the whole file runs in
about a minute and a half on two cores; a failure prints the request as a ``curl`` line. The
generation is derandomized (the same requests every run, no example database), so ``make test``
does not fail one day in ten; raise ``MAX_EXAMPLES`` or drop ``derandomize`` to explore further.

The document is the app's own (``create_app(...).openapi()``, read when the tests are collected,
so each operation is a test of its own); ``test_the_served_document_is_the_one_fuzzed`` checks
that ``/openapi.json`` serves the same one.

Exclusions and adjustments (each for a reason):

- ``wait_s`` of the rig commands is capped at ``MAX_WAIT_S`` seconds in the generated bodies
  (values outside the valid 0-30 s stay, so they are still refused): a move that waits up to
  30 s for the motors would make the run minutes long and tells nothing more than a short wait.
- The admin's own account is not the target of the user routes: a generated name ``admin``
  is changed to another one, since a new password or role for it would end the run's token
  (the last admin cannot be disabled or demoted: 409, tested in ``tests/backend/auth``).
- Checks not run (``EXCLUDED``): ``status_code_conformance`` (401/403/404/409/503 come from
  dependencies the document does not list per operation) and ``positive_data_acceptance``
  (a valid request may be refused by state: an unknown id, a dive already running).
- ``unsupported_method`` is not run on ``SHADOWED`` paths (see there).
- No unknown query parameters are generated: the routes ignore them, as FastAPI does.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import httpx
import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.specs.openapi.checks import (
    positive_data_acceptance,
    status_code_conformance,
    unsupported_method,
)

from backend.auth.policy import OPEN_PATHS
from backend.config import load_settings
from backend.main import create_app
from tests.backend.auth.auth_helpers import ADMIN_PASSWORD
from tests.backend.service_helpers import app_settings, running_app

pytestmark = pytest.mark.slow

MAX_EXAMPLES = 15
"""Generated requests per operation and phase (Hypothesis' ``max_examples``)."""

MAX_WAIT_S = 0.2
"""Cap on a generated rig command's ``wait_s``, seconds."""

ADMIN = "admin"

EXCLUDED = [
    # 401/403 (auth), 404 (unknown dive, alarm, user), 409 (last admin, rig busy) and 503 (no
    # pipeline, serial link down) come from dependencies and services the document does not
    # list per operation; each is a 4xx/503 with a JSON "detail", which the other checks see.
    status_code_conformance,
    # a valid request may still be refused by state (an unknown id, a dive already running).
    positive_data_acceptance,
]
"""Schemathesis checks not run, with the reason for each."""

SHADOWED = {
    "/api/jobs/uploads",
    "/api/versions/rollback",
    "/api/versions/import",
    "/api/versions/history",
    "/api/versions/backup",
}
"""Literal paths that a sibling template also matches (``/api/jobs/{job_id}``,
``/api/versions/{version_id}``): a method the literal path lacks (GET; DELETE for the versions'
GET paths) goes to the sibling, which refuses ``uploads`` as a job id with a 422 naming the
field, a clear 4xx, where Schemathesis' ``unsupported_method`` wants a 405."""


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """The running app: its base URL and the first admin's ``Authorization`` header."""
    settings = app_settings(tmp_path_factory.mktemp("fuzz"), admin_password=ADMIN_PASSWORD)
    with running_app(settings) as base:
        answer = httpx.post(
            base + "/api/auth/login",
            json={"username": ADMIN, "password": ADMIN_PASSWORD},
            timeout=30,
        )
        answer.raise_for_status()
        token = answer.json()["access_token"]
        yield {"base": base, "headers": {"Authorization": f"Bearer {token}"}}


schema = schemathesis.openapi.from_dict(create_app(load_settings(None)).openapi())
"""The app's OpenAPI document (the one ``/openapi.json`` serves), read at collection time."""
# Query parameters the document does not name are ignored, as FastAPI (and most HTTP APIs) do,
# not refused: requests with extra ones are not generated as "malformed".
schema.config.generation.update(allow_extra_parameters=False)


def test_the_served_document_is_the_one_fuzzed(served: dict[str, Any]) -> None:
    """``/openapi.json`` of the running app is the document the operations come from."""
    served_document = httpx.get(served["base"] + "/openapi.json", timeout=30).json()
    assert served_document == schema.raw_schema


def _tame(case: Any) -> None:
    """Cap ``wait_s`` and keep the admin's own account (see the module docstring)."""
    body = case.body
    if isinstance(body, dict):
        wait = body.get("wait_s")
        if isinstance(wait, int | float) and not isinstance(wait, bool) and MAX_WAIT_S < wait <= 30:
            body["wait_s"] = MAX_WAIT_S
    params = case.path_parameters or {}
    if params.get("name") == ADMIN:
        params["name"] = ADMIN + "-not"


@schema.parametrize()
@settings(
    max_examples=MAX_EXAMPLES,
    deadline=None,
    suppress_health_check=list(HealthCheck),
    derandomize=True,
    database=None,
)
def test_as_admin(case: Any, served: dict[str, Any]) -> None:
    """No 5xx, answers as documented, malformed input refused with a 4xx."""
    _tame(case)
    excluded = EXCLUDED + ([unsupported_method] if case.operation.path in SHADOWED else [])
    case.call_and_validate(
        base_url=served["base"], headers=served["headers"], excluded_checks=excluded, timeout=30
    )


@schema.parametrize()
@settings(
    max_examples=MAX_EXAMPLES,
    deadline=None,
    suppress_health_check=list(HealthCheck),
    derandomize=True,
    database=None,
)
def test_without_token(case: Any, served: dict[str, Any]) -> None:
    """Only the open routes answer without a token; the others say 401; never a 5xx."""
    _tame(case)
    answer = case.call(base_url=served["base"], timeout=30)
    assert answer.status_code < 500, answer.text
    if case.operation.path not in OPEN_PATHS:
        assert answer.status_code == 401, (case.method, case.formatted_path, answer.text)


# What the runs above found, one request each.


def test_a_405_lists_every_method_of_the_path(served: dict[str, Any]) -> None:
    """``/api/users`` has GET and POST routes: ``Allow`` names both, not only the first's."""
    answer = httpx.request("OPTIONS", served["base"] + "/api/users", headers=served["headers"])
    assert answer.status_code == 405
    assert answer.headers["allow"] == "GET, POST"
    assert answer.json() == {"detail": "Method Not Allowed"}


def test_a_refused_telemetry_span_is_a_documented_422(served: dict[str, Any]) -> None:
    """A span the route refuses is a list of errors with ``loc`` and ``msg``, as every 422."""
    answer = httpx.get(
        served["base"] + "/api/telemetry", params={"end": 0}, headers=served["headers"]
    )
    assert answer.status_code == 422
    (error,) = answer.json()["detail"]
    assert error["loc"] == ["query", "start"] and "0 <= start < end" in error["msg"]


@pytest.mark.parametrize(
    ("path", "body"),
    [
        ("/api/rig/move", {"axis": "L", "steps": 0, "wait_s": False}),
        ("/api/rig/home", {"wait_s": "0.1"}),
        ("/api/rig/auto-verge", {"distance_m": True}),
    ],
)
def test_rig_numbers_are_strict(served: dict[str, Any], path: str, body: dict[str, Any]) -> None:
    """``false`` or ``"0.1"`` for seconds or metres is refused with a 422, not read as a number."""
    answer = httpx.post(served["base"] + path, json=body, headers=served["headers"])
    assert answer.status_code == 422, answer.text
    assert answer.json()["detail"][0]["loc"][0] == "body"
