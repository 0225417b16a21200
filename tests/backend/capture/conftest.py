"""Shared fixtures of the capture tests: rendered chessboard pairs of the simulated rig."""

from __future__ import annotations

import pytest

from hw.cameras import FramePair, open_source


@pytest.fixture(scope="session")
def rendered() -> list[FramePair]:
    """Four pairs of the simulated rig's chessboard, a new pose each."""
    url = "sim://?target=chessboard&medium=air&scale=0.5&view_every=1"
    with open_source(url) as source:
        return [source.read(timeout=60) for _ in range(4)]
