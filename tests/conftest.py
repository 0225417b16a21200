"""Fixtures for the whole suite: where the shared real data sets live."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data`` beside the checkout, or ``$VERGECAL_SHARED_DATA``: real public data."""
    path = Path(os.environ.get("VERGECAL_SHARED_DATA", REPO.parent / "shared" / "data"))
    if not (path / "README.md").is_file():
        pytest.fail(
            f"the shared data sets are not at {path}: check out beside ../shared "
            "or set VERGECAL_SHARED_DATA"
        )
    return path


@pytest.fixture(scope="session")
def opencv_pairs(shared_data: Path) -> Path:
    """OpenCV's stereo chessboard sample: 13 pairs ``leftNN.jpg`` / ``rightNN.jpg``, 9x6 corners."""
    return shared_data / "opencv_stereo_chessboard"


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Skip ``@pytest.mark.hardware`` tests (a real rig attached) unless VERGECAL_HARDWARE=1."""
    if os.environ.get("VERGECAL_HARDWARE") == "1":
        return
    skip = pytest.mark.skip(reason="needs a real rig: set VERGECAL_HARDWARE=1")
    for item in items:
        if "hardware" in item.keywords:
            item.add_marker(skip)
