"""Every route of the app against the role policy, by real HTTP requests on 127.0.0.1.

- the policy table (``backend.auth.policy.policy_table``) covers every route of the OpenAPI
  document, and no state-changing route lacks a role check;
- without a token every route but the open ones answers 401, even with a malformed body;
- every state-changing route answers 403 to a ``support`` user (bar self-service ones), even
  with a malformed body;
- each role is refused (403) exactly where the table says, and let through elsewhere
  (any answer but 401/403: the request bodies are deliberately invalid, so little runs);
- WebSocket routes refuse a connection without ``?token=`` and take one with it.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from backend.auth.policy import MISSING, OPEN_PATHS, SELF_SERVICE, STATE_CHANGING, policy_table
from backend.main import create_app
from calib_store.models import ROLES
from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, role_headers
from tests.backend.service_helpers import app_settings, running_app

Operation = tuple[str, str, dict[str, Any]]


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, dict[str, Any]]]:
    """The running app, its base URL and a logged-in user of each role."""
    settings = app_settings(tmp_path_factory.mktemp("roles"), admin_password=ADMIN_PASSWORD)
    with running_app(settings) as base, httpx.Client(base_url=base, timeout=30) as client:
        yield base, {"client": client, "roles": role_headers(client)}


@pytest.fixture(scope="module")
def operations(served: tuple[str, dict[str, Any]]) -> list[Operation]:
    """(method, path template, OpenAPI operation) of every route in ``/openapi.json``."""
    document = served[1]["client"].get("/openapi.json").json()
    return [
        (method.upper(), path, operation)
        for path, item in document["paths"].items()
        for method, operation in item.items()
        if method.upper() in {"GET", "POST", "PUT", "PATCH", "DELETE"}
    ]


@pytest.fixture(scope="module")
def table(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, str], str]:
    """The policy table of the app: (method, path) -> access."""
    app = create_app(app_settings(tmp_path_factory.mktemp("table")))
    return {(row.method, row.path): row.access for row in policy_table(app)}


def _url(path: str, operation: dict[str, Any]) -> str:
    """``path`` with plausible values for its parameters (ids 1, names ``nobody``)."""
    for parameter in operation.get("parameters", []):
        if parameter["in"] == "path":
            kind = parameter.get("schema", {}).get("type")
            value = "1" if kind == "integer" else "nobody"
            path = path.replace("{" + parameter["name"] + "}", value)
    return path


def _send(
    client: httpx.Client, method: str, url: str, headers: dict[str, str], body: bytes = b"[]"
) -> httpx.Response:
    headers = {**headers, "Content-Type": "application/json"}
    if method == "GET":
        return client.get(url, headers=headers)
    return client.request(method, url, headers=headers, content=body)


def test_the_policy_covers_every_route(
    operations: list[Operation], table: dict[tuple[str, str], str]
) -> None:
    assert len(operations) >= 10
    for method, path, _ in operations:
        assert (method, path) in table, f"{method} {path} has no policy"
    missing = [f"{m} {p}" for (m, p), access in table.items() if access == MISSING]
    assert not missing, f"state-changing routes without require_role(...): {missing}"
    for (method, path), access in table.items():
        if method in STATE_CHANGING and (method, path) not in SELF_SERVICE and access != "open":
            assert "support" not in access, f"{method} {path} lets support change something"


def test_without_a_token_every_route_but_the_open_ones_is_401(
    served: tuple[str, dict[str, Any]], operations: list[Operation]
) -> None:
    client = served[1]["client"]
    for method, path, operation in operations:
        url = _url(path, operation)
        for body in (b"[]", b"{not json"):
            response = _send(client, method, url, {}, body)
            if path in OPEN_PATHS:
                assert response.status_code not in (401, 403), f"{method} {path} is open"
                continue
            assert response.status_code == 401, f"{method} {url}: {response.status_code}"
            assert response.json()["detail"].startswith("not authenticated")
    assert client.get("/api/no-such-route").status_code == 401  # not even its absence leaks


def test_support_may_change_nothing(
    served: tuple[str, dict[str, Any]], operations: list[Operation]
) -> None:
    client, support = served[1]["client"], served[1]["roles"]["support"]
    changing = [
        (m, p, o)
        for m, p, o in operations
        if m in STATE_CHANGING and p not in OPEN_PATHS and (m, p) not in SELF_SERVICE
    ]
    assert changing
    for method, path, operation in changing:
        for body in (b"[]", b"{not json"):  # refused before the body is even parsed
            response = _send(client, method, _url(path, operation), support, body)
            assert response.status_code == 403, f"{method} {path}: {response.status_code}"
            assert "support" in response.json()["detail"]


@pytest.mark.parametrize("role", ROLES)
def test_each_role_is_refused_exactly_where_the_table_says(
    served: tuple[str, dict[str, Any]],
    operations: list[Operation],
    table: dict[tuple[str, str], str],
    role: str,
) -> None:
    client, headers = served[1]["client"], served[1]["roles"][role]
    for method, path, operation in operations:
        access = table[(method, path)]
        allowed = access in ("open", "any user", "self-service") or role in access.split(", ")
        response = _send(client, method, _url(path, operation), headers)
        if allowed:
            assert response.status_code not in (401, 403), (
                f"{role} refused on {method} {path}: {response.text}"
            )
        else:
            assert response.status_code == 403, f"{role} let through on {method} {path}"


def test_websocket_routes_take_the_token_as_a_query_parameter(
    served: tuple[str, dict[str, Any]], table: dict[tuple[str, str], str]
) -> None:
    base = served[0].replace("http://", "ws://")
    token = served[1]["roles"]["support"]["Authorization"].removeprefix("Bearer ")
    paths = [path for (method, path) in table if method == "WS"]
    if not paths:
        pytest.skip("no WebSocket route yet")
    for path in paths:
        for query in ("", "?token=nonsense"):
            with pytest.raises(InvalidStatus) as refused:
                connect(base + path + query, open_timeout=10).close()
            assert refused.value.response.status_code == 401
        with connect(f"{base}{path}?token={token}", open_timeout=10) as ws:
            assert ws.protocol.state.name == "OPEN"


def test_a_websocket_token_never_reaches_the_log(
    served: tuple[str, dict[str, Any]],
    table: dict[tuple[str, str], str],
    caplog: pytest.LogCaptureFixture,
) -> None:
    paths = [path for (method, path) in table if method == "WS"]
    if not paths:
        pytest.skip("no WebSocket route yet")
    token = served[1]["roles"]["support"]["Authorization"].removeprefix("Bearer ")
    caplog.set_level(logging.INFO, logger="uvicorn.error")
    base = served[0].replace("http://", "ws://")
    with connect(f"{base}{paths[0]}?token={token}", open_timeout=10):
        pass
    with pytest.raises(InvalidStatus):
        connect(f"{base}{paths[0]}?token=not-{token}", open_timeout=10)
    lines = [r.getMessage() for r in caplog.records if "WebSocket" in r.getMessage()]
    assert any("token=***" in line for line in lines), lines
    assert token not in caplog.text
