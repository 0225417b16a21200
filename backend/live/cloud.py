"""Point cloud stage: the disparity map triangulated, coloured by the left image, cleaned, capped.

Points come from ``backend.stereo.points_from_disparity`` (pinhole or exact refracted rays) on a
regular sub-sample of the map; open3d then down-samples them to one point per voxel and removes
statistical outliers (points whose mean distance to their neighbours is more than ``std_ratio``
standard deviations above the average). Beyond ``max_points`` a seeded uniform sample is kept,
so a browser or viser never gets an unbounded cloud.

open3d holds Python's GIL while it works, so by default (``worker_process``) the open3d part runs
in one shared child process (``backend.live.cloud_worker``); the points go there and back
pickled (a few hundred KB).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from backend.live.cloud_worker import CloudWorker, clean_cloud
from backend.live.settings import CloudSettings
from backend.stereo.model import StereoModel
from backend.stereo.triangulate import points_from_disparity

SAMPLE_SEED = 0


@dataclass(frozen=True, eq=False)
class Cloud:
    """A coloured point cloud in the left camera frame.

    Attributes:
        points_m: (N, 3) float32 points, left camera frame, metres.
        colours: (N, 3) uint8 RGB of each point (from the rectified left image).
        triangulated: points before the down-sample, the outlier removal and the cap.
    """

    points_m: np.ndarray
    colours: np.ndarray
    triangulated: int


def point_cloud(
    model: StereoModel, disparity: np.ndarray, left_rectified: np.ndarray, settings: CloudSettings
) -> Cloud:
    """The cloud of a rectified disparity map.

    Args:
        model: the stereo model the map was matched with (at the frames' size).
        disparity: (h, w) float32 rectified disparity, pixels, NaN invalid.
        left_rectified: (h, w, 3) BGR or (h, w) grey uint8 rectified left image.
        settings: sub-sample step, voxel, outlier removal, cap, worker process.

    Raises:
        CloudError: the worker process failed (the next call starts a new one).
    """
    cloud = points_from_disparity(model, disparity, step=settings.step)
    n = len(cloud.points_m)
    if n == 0:
        return Cloud(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint8), 0)
    cols = cloud.rectified_px[:, 0].astype(np.intp)
    rows = cloud.rectified_px[:, 1].astype(np.intp)
    image = left_rectified if left_rectified.ndim == 3 else left_rectified[:, :, None].repeat(3, 2)
    rgb = np.ascontiguousarray(image[rows, cols][:, ::-1])
    points = cloud.points_m.astype(np.float32)
    if settings.worker_process:
        points, rgb = _worker.clean(points, rgb, settings)
    else:
        points, rgb = clean_cloud(points, rgb, settings)
    if len(points) > settings.max_points:
        keep = np.random.default_rng(SAMPLE_SEED).choice(
            len(points), settings.max_points, replace=False
        )
        keep.sort()
        points, rgb = points[keep], rgb[keep]
    return Cloud(points, rgb, n)


_worker = CloudWorker()
"""The process-wide cloud worker (one child process, started on first use)."""


def shutdown_worker() -> None:
    """Stop the cloud worker's child process (if started); the next cloud starts a new one."""
    _worker.close()
