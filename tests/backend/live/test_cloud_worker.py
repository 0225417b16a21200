"""The point cloud's open3d work in a child process: the same answer, and failures contained."""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator

import numpy as np
import pytest

from backend.live.cloud_worker import CloudError, CloudWorker, clean_cloud
from backend.live.settings import CloudSettings


def cloud(n: int = 5000) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(3)
    points = np.column_stack(
        [rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), 2.0 + rng.normal(0, 0.005, n)]
    ).astype(np.float32)
    points[:20, 2] = 5.0  # far outliers
    colours = rng.integers(0, 256, (n, 3), dtype=np.uint8)
    return points, colours


@pytest.fixture(scope="module")
def worker() -> Iterator[CloudWorker]:
    """One worker for the module (its child imports open3d once)."""
    worker = CloudWorker()
    yield worker
    worker.close()


def test_the_child_answers_as_open3d_does_here(worker: CloudWorker) -> None:
    points, colours = cloud()
    settings = CloudSettings(voxel_m=0.02)
    kept, kept_colours = worker.clean(points, colours, settings)
    here, here_colours = clean_cloud(points, colours, settings)
    np.testing.assert_array_equal(kept, here)
    np.testing.assert_array_equal(kept_colours, here_colours)
    assert 1000 < len(kept) < len(points) and kept.dtype == np.float32
    assert np.all(kept[:, 2] < 3.0)  # the outliers are gone


def test_a_dead_worker_is_replaced(worker: CloudWorker) -> None:
    points, colours = cloud(500)
    worker.clean(points, colours, CloudSettings())
    assert worker._process is not None
    first = worker._process.pid
    os.kill(first, signal.SIGKILL)
    worker._process.wait()
    kept, _ = worker.clean(points, colours, CloudSettings())  # a new child
    assert len(kept) > 0 and worker._process is not None and worker._process.pid != first


def test_a_worker_that_does_not_answer_is_killed() -> None:
    points, colours = cloud(200_000)
    impatient = CloudWorker(timeout_s=1e-4)
    try:
        with pytest.raises(CloudError, match="no answer in"):
            impatient.clean(points, colours, CloudSettings())
        assert impatient._process is None
    finally:
        impatient.close()


def test_an_error_in_the_child_is_reported_and_it_keeps_serving(worker: CloudWorker) -> None:
    points, colours = cloud(500)
    with pytest.raises(CloudError, match="failed: "):
        worker.clean(points[:, :2], colours, CloudSettings())  # not (N, 3)
    pid = worker._process.pid if worker._process else None
    kept, _ = worker.clean(points, colours, CloudSettings())
    assert len(kept) > 0 and worker._process is not None and worker._process.pid == pid
