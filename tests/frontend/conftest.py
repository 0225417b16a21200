"""Fixtures of the dashboard's browser tests: ONE app for the package (every view's test module
shares it, to keep ``make test`` short), one headless Chromium, a fresh page per test.

Both end with the package's last test (``scope="package"``), not with the session: Playwright's
sync API keeps an event loop running in the main thread while its browser is open, and a later
test of another package that calls ``asyncio.run`` would fail ("cannot be called from a running
event loop"; ``pytest tests/frontend tests/backend`` showed it).

The app: the simulated tank in water at quarter size, 5 fps, its exact refractive calibration
active (the live view shows rectified images and a disparity with its scale), a CPU warning rule
at 1 C (an alarm raised at once that stays, for the top bar's count), a user of each role
(password ``ROLE-password``; admin ``ADMIN_PASSWORD``). Tests share it: they must not depend on
what another test left (make their own versions, dives, sessions; read states fresh).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from hw.sim import SimRig
from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, role_headers
from tests.backend.live.helpers import water_doc_from_truth
from tests.backend.live.test_live_service import save_active
from tests.backend.service_helpers import app_settings, running_app
from tests.frontend.browser import DESKTOP, chromium, require_browser
from tests.frontend.pages import PATIENCE_MS


@pytest.fixture(scope="package")
def base(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """The base URL of the running app (see the module docstring)."""
    require_browser()
    from calib_store.db import open_store

    folder = tmp_path_factory.mktemp("dashboard")
    rules = folder / "rules.yaml"  # a warning raised at once that stays: the top bar counts it
    rules.write_text("rules:\n  - {name: cpu_warning, threshold: 1.0}\n")
    settings = app_settings(folder, admin_password=ADMIN_PASSWORD, alarm_rules=rules)
    store = open_store(settings.data_dir)
    try:
        rig = SimRig(medium="water", target="scene", image_scale=0.25)
        save_active(store, water_doc_from_truth(rig.truth()), 0)
    finally:
        store.close()
    with running_app(settings) as url, httpx.Client(base_url=url, timeout=60) as client:
        role_headers(client)
        yield url


@pytest.fixture(scope="package")
def browser() -> Iterator[Any]:
    """One headless Chromium for the package (``playwright.sync_api.Browser``)."""
    require_browser()
    with chromium() as browser:
        yield browser


@pytest.fixture
def page(browser: Any) -> Iterator[Any]:
    """A fresh page (its own context: no token left from another test); page errors fail it."""
    context = browser.new_context(viewport=DESKTOP)
    page = context.new_page()
    page.set_default_timeout(PATIENCE_MS)
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    yield page
    context.close()
    assert not errors, f"the page raised: {errors}"
