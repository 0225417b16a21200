"""Apps of their own for the browser tests that cannot share the session's (``conftest.base``).

``chessboard_app`` is the rig showing its chessboard in air, served from a snapshot of the built
dashboard (``dashboard_snapshot``) so another run's ``vite build`` cannot swap the files under
its pages.
"""

from __future__ import annotations

import re
import shutil
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx

from backend.config import FRONTEND_DIR
from tests.backend.auth.auth_helpers import ADMIN_PASSWORD, role_headers
from tests.backend.service_helpers import app_settings, running_app
from tests.backend.story_steps import CHESSBOARD_CAMERAS, wait_for_cameras
from tests.frontend.browser import require_browser


def dashboard_snapshot(folder: Path) -> Path:
    """A copy of the built dashboard, whole (index.html and every asset it names): other test runs
    may rebuild ``frontend/dist`` while a module's pages load."""
    for _ in range(20):
        shutil.rmtree(folder, ignore_errors=True)
        try:
            shutil.copytree(FRONTEND_DIR, folder)
            index = (folder / "index.html").read_text()
            names = re.findall(r'(?:src|href)="/(assets/[^"]+)"', index)
        except (OSError, shutil.Error):
            names = []
        if names and all((folder / name).is_file() for name in names):
            return folder
        time.sleep(0.5)
    raise AssertionError(f"no whole build in {FRONTEND_DIR}")


@contextmanager
def chessboard_app(folder: Path, **settings: Any) -> Iterator[dict[str, Any]]:
    """The app on the simulated rig showing its chessboard in air (half size, a pose per pair).

    Args:
        folder: the app's data folder (and its dashboard snapshot in ``dist``).
        settings: more ``app_settings`` fields (``live=False``, ``serial="sim?medium=air"``).

    Yields:
        ``{"url", "client", "roles"}``: the base URL, an ``httpx.Client`` on it, and the
        headers of a logged-in user of each role; the cameras are giving pairs.
    """
    require_browser()
    options = {"cameras": CHESSBOARD_CAMERAS, "medium": "air", **settings}
    app = app_settings(
        folder,
        frontend_dir=dashboard_snapshot(folder / "dist"),
        admin_password=ADMIN_PASSWORD,
        **options,
    )
    with running_app(app) as url, httpx.Client(base_url=url, timeout=60) as client:
        roles = role_headers(client)
        wait_for_cameras(client, roles["operator"])
        yield {"url": url, "client": client, "roles": roles}
