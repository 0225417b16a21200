"""The refractive (flat-port) underwater calibration: in-air intrinsics kept, port distance fitted.

Each camera looks into water through a flat port perpendicular to its optical axis
(``backend.stereo.refraction``). The glass thickness and both refractive indices are known (the
port's drawing, the water); the distance from the optical centre to the glass is what a drawing
does not give precisely, so it is estimated per camera from in-water chessboard views: the port
distance and every view's board pose minimise the reprojection error of the exact refractive
projection (Levenberg-Marquardt, ``scipy.optimize.least_squares``), with the in-air ``K``, ``dist``
and the in-air extrinsics ``R``, ``T`` held fixed. The result is a ``StereoModel`` with ports, which
``backend.stereo`` rectifies and triangulates with the exact rays.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import lil_matrix

from backend.calibration.board import ChessBoard
from backend.calibration.detect import PairDetection
from backend.stereo.model import CameraIntrinsics, FlatPort, StereoModel
from backend.stereo.refraction import pixel_rays, project_through_port

DEFAULT_PORT = FlatPort(distance_m=0.03, thickness_m=0.008, n_glass=1.49, n_water=1.333)
"""Start value and known constants of the tank rig's ports (ARCHITECTURE.md)."""

DISTANCE_BOUNDS_M = (0.0, 0.3)
"""Port distances searched, metres."""

MIN_VIEWS = 3
MAX_EVALUATIONS = 200
"""Cap of least-squares iterations per camera (it converges in 10-20)."""


class RefractiveError(ValueError):
    """Too few usable views, or images that do not belong to the air calibration."""


@dataclass(frozen=True)
class PortFit:
    """The fitted port of one camera.

    Attributes:
        distance_m: optical centre to the inner glass face, metres.
        distance_sigma_m: its 1-sigma standard deviation (from the Jacobian and the residual RMS).
        rms_px: reprojection RMS of the refractive model over the views used, pixels.
        pinhole_rms_px: reprojection RMS of the paraxial pinhole (focal x n_water, the `scale`
            approximation) on the same views, poses refitted, pixels: what refraction explains.
        per_view_rms_px: view name -> reprojection RMS, pixels.
    """

    distance_m: float
    distance_sigma_m: float
    rms_px: float
    pinhole_rms_px: float
    per_view_rms_px: dict[str, float]

    def to_dict(self) -> dict[str, object]:
        """JSON-ready fields."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class RefractiveCalibration:
    """A flat-port underwater calibration.

    Attributes:
        model: the stereo model with ports (in-air K, dist, R, T), medium "water".
        left: the left camera's port fit.
        right: the right camera's port fit.
        views_used: names of the views seen whole by both cameras and used.
        stereo_residual_mm: median distance between each view's board origin seen by the left
            camera and by the right camera mapped through the in-air extrinsics, millimetres: how
            well the kept extrinsics agree with the water views.
        stereo_residual_deg: the same for the board orientation, degrees.
    """

    model: StereoModel
    left: PortFit
    right: PortFit
    views_used: tuple[str, ...]
    stereo_residual_mm: float
    stereo_residual_deg: float

    def to_dict(self) -> dict[str, object]:
        """JSON-ready summary of the fit (the model itself: ``stereo_model_to_dict``)."""
        return {
            "left": self.left.to_dict(),
            "right": self.right.to_dict(),
            "views_used": list(self.views_used),
            "stereo_residual_mm": self.stereo_residual_mm,
            "stereo_residual_deg": self.stereo_residual_deg,
        }


def calibrate_refractive(
    air: StereoModel,
    views: Sequence[PairDetection],
    board: ChessBoard,
    *,
    port: FlatPort = DEFAULT_PORT,
) -> RefractiveCalibration:
    """Fit each camera's port distance from in-water chessboard views.

    Args:
        air: the in-air pinhole stereo calibration of the rig (kept: K, dist, R, T).
        views: in-water chessboard detections of the same rig at the same verge position.
        board: the chessboard (corner coordinates, metres).
        port: the port's known glass thickness and indices; its distance is the start value.

    Returns:
        The refractive calibration.

    Raises:
        RefractiveError: fewer than 3 views with the whole board in both images, images of
            another size than the calibration, or an air calibration that already has ports.
    """
    if air.refractive:
        raise RefractiveError("the air calibration already has ports: give the in-air one")
    usable = [v for v in views if v.usable]
    if len(usable) < MIN_VIEWS:
        raise RefractiveError(
            f"need {MIN_VIEWS} or more in-water views with the whole board in both images, "
            f"got {len(usable)} of {len(views)}"
        )
    sizes = {v.left.image_size for v in usable} | {v.right.image_size for v in usable}
    if sizes != {air.image_size}:
        raise RefractiveError(
            f"the water views are {sorted(sizes)}, the air calibration is {air.image_size}"
        )
    names = tuple(v.name for v in usable)
    objects = board.object_points().astype(np.float64)
    fits, poses = [], []
    for camera, side in ((air.left, "left"), (air.right, "right")):
        corners = [
            np.asarray(getattr(v, side).corners, dtype=np.float64).reshape(-1, 2) for v in usable
        ]
        fit, camera_poses = _fit_port(camera, corners, objects, names, port)
        fits.append(fit)
        poses.append(camera_poses)
    model = dataclasses.replace(
        air,
        medium="water",
        left=_with_port(air.left, port, fits[0].distance_m),
        right=_with_port(air.right, port, fits[1].distance_m),
    )
    residual_mm, residual_deg = _stereo_residual(air, poses[0], poses[1])
    return RefractiveCalibration(
        model=model,
        left=fits[0],
        right=fits[1],
        views_used=names,
        stereo_residual_mm=residual_mm,
        stereo_residual_deg=residual_deg,
    )


def with_ports(air: StereoModel, ports: StereoModel) -> StereoModel:
    """The in-air model ``air`` behind the ports of the refractive model ``ports``.

    The ports are fixed to the cameras, so a port fit made at one verge position holds at every
    other: the in-air extrinsics of a new position (e.g. the verged model's prediction) plus the
    ports of an earlier refractive calibration give the water calibration of that position.

    Raises:
        RefractiveError: ``air`` already has ports, ``ports`` has none, or the cameras differ.
    """
    if air.refractive or not ports.refractive:
        raise RefractiveError("give an in-air calibration and a refractive one to take ports from")
    for side in ("left", "right"):
        a, p = getattr(air, side), getattr(ports, side)
        if a.K != p.K or a.dist != p.dist or air.image_size != ports.image_size:
            raise RefractiveError(
                f"the {side} camera's intrinsics differ between the two calibrations: the ports "
                f"were fitted for other intrinsics"
            )
    assert ports.left.port is not None and ports.right.port is not None
    return dataclasses.replace(
        air,
        medium="water",
        left=dataclasses.replace(air.left, port=ports.left.port),
        right=dataclasses.replace(air.right, port=ports.right.port),
    )


def _with_port(camera: CameraIntrinsics, port: FlatPort, distance_m: float) -> CameraIntrinsics:
    return dataclasses.replace(camera, port=dataclasses.replace(port, distance_m=distance_m))


Pose = tuple[np.ndarray, np.ndarray]
"""(rvec (3,), tvec (3,)) of the board in a camera frame, metres."""


def _fit_port(
    camera: CameraIntrinsics,
    corners: list[np.ndarray],
    objects: np.ndarray,
    names: tuple[str, ...],
    port: FlatPort,
) -> tuple[PortFit, list[Pose]]:
    """Port distance + board poses of one camera by least squares on the refractive reprojection."""
    start = _with_port(camera, port, port.distance_m)
    initial = [_central_pose(start, c, objects) for c in corners]
    n_views, n_points = len(corners), len(objects)
    observed = np.concatenate(corners).ravel()

    def residuals(x: np.ndarray) -> np.ndarray:
        cam = _with_port(camera, port, float(x[0]))
        poses = x[1:].reshape(n_views, 6)
        rotations = np.stack([np.asarray(cv2.Rodrigues(p[:3])[0], np.float64) for p in poses])
        points = np.einsum("vij,nj->vni", rotations, objects) + poses[:, None, 3:]
        projected = project_through_port(cam, points.reshape(-1, 3)).ravel()
        return np.nan_to_num(projected - observed, nan=1e3)

    sparsity = lil_matrix((2 * n_views * n_points, 1 + 6 * n_views), dtype=int)
    sparsity[:, 0] = 1
    for k in range(n_views):
        sparsity[2 * k * n_points : 2 * (k + 1) * n_points, 1 + 6 * k : 7 + 6 * k] = 1
    x0 = np.concatenate([[port.distance_m], *[np.concatenate(p) for p in initial]])
    lower = np.full_like(x0, -np.inf)
    upper = np.full_like(x0, np.inf)
    lower[0], upper[0] = DISTANCE_BOUNDS_M
    x0[0] = np.clip(x0[0], *DISTANCE_BOUNDS_M)
    solution = least_squares(
        residuals,
        x0,
        jac_sparsity=sparsity,
        bounds=(lower, upper),
        method="trf",
        ftol=1e-10,
        xtol=1e-10,
        max_nfev=MAX_EVALUATIONS,
    )
    r = solution.fun.reshape(n_views, n_points, 2)
    per_view = np.sqrt(np.mean(np.sum(r * r, axis=2), axis=1))
    dof = max(r.size - len(x0), 1)
    sigma2 = float(np.sum(r * r)) / dof
    jac = solution.jac.toarray() if hasattr(solution.jac, "toarray") else solution.jac
    try:
        covariance = np.linalg.inv(jac.T @ jac) * sigma2
        distance_sigma = float(np.sqrt(max(covariance[0, 0], 0.0)))
    except np.linalg.LinAlgError:
        distance_sigma = float("inf")
    fit = PortFit(
        distance_m=float(solution.x[0]),
        distance_sigma_m=distance_sigma,
        rms_px=float(np.sqrt(np.mean(np.sum(r * r, axis=2)))),
        pinhole_rms_px=_paraxial_pinhole_rms(camera, port, corners, objects),
        per_view_rms_px={n: float(v) for n, v in zip(names, per_view, strict=True)},
    )
    poses = [
        (solution.x[1 + 6 * k : 4 + 6 * k].copy(), solution.x[4 + 6 * k : 7 + 6 * k].copy())
        for k in range(n_views)
    ]
    return fit, poses


def _central_pose(camera: CameraIntrinsics, corners: np.ndarray, objects: np.ndarray) -> Pose:
    """Board pose from the corners' water directions as if the camera were central (start value)."""
    _, directions = pixel_rays(camera, corners)
    normalized = directions[:, :2] / directions[:, 2:3]
    ok, rvec, tvec = cv2.solvePnP(
        objects, normalized.reshape(-1, 1, 2), np.eye(3), np.zeros(5), flags=cv2.SOLVEPNP_ITERATIVE
    )
    if not ok:
        raise RefractiveError("solvePnP found no board pose for a water view")
    return rvec.ravel(), tvec.ravel()


def _paraxial_pinhole_rms(
    camera: CameraIntrinsics, port: FlatPort, corners: list[np.ndarray], objects: np.ndarray
) -> float:
    """Reprojection RMS of the in-air camera with its focal length x n_water (poses refitted)."""
    K = camera.K_array.copy()
    K[:2, :2] *= port.n_water
    squares = []
    for c in corners:
        ok, rvec, tvec = cv2.solvePnP(objects, c.reshape(-1, 1, 2), K, camera.dist_array)
        if not ok:
            continue
        projected, _ = cv2.projectPoints(objects, rvec, tvec, K, camera.dist_array)
        squares.append(np.sum((projected.reshape(-1, 2) - c) ** 2, axis=1))
    return float(np.sqrt(np.mean(np.concatenate(squares)))) if squares else float("nan")


def _stereo_residual(air: StereoModel, left: list[Pose], right: list[Pose]) -> tuple[float, float]:
    """Median disagreement of the left and right board poses through the in-air extrinsics."""
    R = np.array(air.R_right_left)
    T = np.array(air.T_right_left)
    mm, deg = [], []
    for (rl, tl), (rr, tr) in zip(left, right, strict=True):
        R_left_board = cv2.Rodrigues(rl)[0]
        R_right_board = cv2.Rodrigues(rr)[0]
        mm.append(1000.0 * float(np.linalg.norm(R @ tl + T - tr)))
        delta = np.asarray((R @ R_left_board).T @ R_right_board, dtype=np.float64)
        deg.append(float(np.degrees(np.linalg.norm(cv2.Rodrigues(delta)[0]))))
    return float(np.median(mm)), float(np.median(deg))
