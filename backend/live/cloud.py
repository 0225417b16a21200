"""Point cloud stage: the disparity map triangulated, coloured by the left image, cleaned, capped.

Points come from ``backend.stereo.points_from_disparity`` (pinhole or exact refracted rays) on a
regular sub-sample of the map; open3d then down-samples them to one point per voxel and removes
statistical outliers (points whose mean distance to their neighbours is more than ``std_ratio``
standard deviations above the average). Beyond ``max_points`` a seeded uniform sample is kept,
so a browser or viser never gets an unbounded cloud.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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
        settings: sub-sample step, voxel, outlier removal, cap.
    """
    import open3d as o3d  # heavy: imported when a cloud is first built

    cloud = points_from_disparity(model, disparity, step=settings.step)
    n = len(cloud.points_m)
    cols = cloud.rectified_px[:, 0].astype(np.intp)
    rows = cloud.rectified_px[:, 1].astype(np.intp)
    image = left_rectified if left_rectified.ndim == 3 else left_rectified[:, :, None].repeat(3, 2)
    rgb = image[rows, cols][:, ::-1]
    if n == 0:
        return Cloud(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint8), 0)
    pcd = o3d.geometry.PointCloud()
    pcd.points = o3d.utility.Vector3dVector(cloud.points_m)
    pcd.colors = o3d.utility.Vector3dVector(rgb.astype(np.float64) / 255.0)
    if settings.voxel_m > 0:
        pcd = pcd.voxel_down_sample(settings.voxel_m)
    if settings.outlier_neighbours > 0 and len(pcd.points) > settings.outlier_neighbours:
        pcd, _ = pcd.remove_statistical_outlier(
            nb_neighbors=settings.outlier_neighbours, std_ratio=settings.outlier_std_ratio
        )
    points = np.asarray(pcd.points, dtype=np.float32)
    colours = np.clip(np.rint(np.asarray(pcd.colors) * 255.0), 0, 255).astype(np.uint8)
    if len(points) > settings.max_points:
        keep = np.random.default_rng(SAMPLE_SEED).choice(
            len(points), settings.max_points, replace=False
        )
        keep.sort()
        points, colours = points[keep], colours[keep]
    return Cloud(points, colours, n)
