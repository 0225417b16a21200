"""The refractive (flat-port) underwater calibration: in-air intrinsics kept, port distance fitted.

Each camera looks into water through a flat port perpendicular to its optical axis
(``backend.stereo.refraction``). The glass thickness and both refractive indices are known (the
port's drawing, the water); the distance from the optical centre to the glass is what a drawing
does not give precisely, so it is estimated per camera from in-water chessboard views: the two
port distance of a camera and every view's board pose minimise the reprojection error of the
exact refractive projection in that camera (trust-region least squares,
``scipy.optimize.least_squares``); the in-air ``K``, ``dist``, ``R``, ``T`` are held fixed, and the
board poses the two cameras find separately, mapped through ``R``, ``T``, check the
extrinsics. The result is a ``StereoModel`` with ports, which ``backend.stereo`` rectifies and
triangulates with exact rays.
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
"""Start value and known constants of the ports: the simulated tank rig's (ARCHITECTURE.md's rig
description); a real port's thickness and glass come from its drawing."""

DISTANCE_BOUNDS_M = (0.0, 0.3)
"""Port distances searched, metres."""

MIN_VIEWS = 3
MAX_EVALUATIONS = 200
"""Cap of least-squares evaluations of a port fit (with Jacobian scaling it needs about 10)."""


class RefractiveError(ValueError):
    """Too few usable views, or images that do not belong to the air calibration."""


@dataclass(frozen=True)
class PortFit:
    """The fitted port of one camera.

    Attributes:
        distance_m: optical centre to the inner glass face, metres.
        distance_sigma_m: its 1-sigma standard deviation (from the Jacobian and the residual RMS;
            the in-air intrinsics' own uncertainty is not in it).
        rms_px: reprojection RMS of the refractive model over the views used, pixels.
        pinhole_rms_px: reprojection RMS of the paraxial pinhole (focal x n_water, the `scale`
            approximation) on the same views, poses refitted, pixels: what refraction explains.
        per_view_rms_px: view name -> reprojection RMS, pixels.
    """

    distance_m: float
    distance_sigma_m: float
    rms_px: float
    pinhole_rms_px: float | None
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
        stereo_residual_mm: median distance between each view's board origin fitted by the left
            camera and by the right camera, mapped through the in-air extrinsics,
            millimetres: how well the kept extrinsics agree with the water views.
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
    # each camera on its own, with its own board poses: fitted together through the in-air R, T,
    # the port distances would absorb the extrinsics' error (see docs/calibration.md)
    solutions, fits = [], []
    for camera, side in ((air.left, "left"), (air.right, "right")):
        corners = [np.asarray(getattr(v, side).corners, np.float64).reshape(-1, 2) for v in usable]
        solution = _solve(camera, corners, objects, port)
        solutions.append(solution)
        fits.append(_port_fit(camera, corners, solution, names, port, objects))
    model = dataclasses.replace(
        air,
        medium="water",
        left=_with_port(air.left, port, fits[0].distance_m),
        right=_with_port(air.right, port, fits[1].distance_m),
    )
    residual_mm, residual_deg = _stereo_residual(air, solutions[0].poses, solutions[1].poses)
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
        if air.image_size != ports.image_size:
            raise RefractiveError(
                f"the image sizes differ ({air.image_size} and {ports.image_size}): the ports "
                f"were fitted for other cameras"
            )
        if a.K != p.K or a.dist != p.dist:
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


@dataclass(frozen=True)
class _Solution:
    distance_m: float
    sigma_m: float
    residuals_px: np.ndarray  # (V, N, 2)
    poses: list[Pose]  # board -> camera, per view


def _solve(
    camera: CameraIntrinsics, corners: list[np.ndarray], objects: np.ndarray, port: FlatPort
) -> _Solution:
    """The camera's port distance and one board pose per view, by least squares.

    The residuals are the reprojection errors of the exact refractive projection, pixels.
    Parameters are scaled by the Jacobian's columns (metres and radians differ by orders of
    magnitude in their effect); a fit that stops without converging, or whose distance runs to
    the bound of ``DISTANCE_BOUNDS_M``, raises ``RefractiveError``.
    """
    initial = [
        _central_pose(_with_port(camera, port, port.distance_m), c, objects) for c in corners
    ]
    n_views, n_points = len(corners), len(objects)
    observed = np.concatenate(corners).ravel()

    def residuals(x: np.ndarray) -> np.ndarray:
        poses = x[1:].reshape(n_views, 6)
        rotations = np.stack([np.asarray(cv2.Rodrigues(p[:3])[0], np.float64) for p in poses])
        points = np.einsum("vij,nj->vni", rotations, objects) + poses[:, None, 3:]
        projected = project_through_port(
            _with_port(camera, port, float(x[0])), points.reshape(-1, 3)
        )
        return np.nan_to_num(projected.ravel() - observed, nan=1e3)

    sparsity = lil_matrix((2 * n_views * n_points, 1 + 6 * n_views), dtype=int)
    sparsity[:, 0] = 1
    for k in range(n_views):
        sparsity[2 * k * n_points : 2 * (k + 1) * n_points, 1 + 6 * k : 7 + 6 * k] = 1
    x0 = np.concatenate(
        [[np.clip(port.distance_m, *DISTANCE_BOUNDS_M)], *map(np.concatenate, initial)]
    )
    lower, upper = np.full_like(x0, -np.inf), np.full_like(x0, np.inf)
    lower[0], upper[0] = DISTANCE_BOUNDS_M
    solution = least_squares(
        residuals,
        x0,
        jac_sparsity=sparsity,
        bounds=(lower, upper),
        method="trf",
        x_scale="jac",
        max_nfev=MAX_EVALUATIONS,
    )
    if solution.status <= 0:
        raise RefractiveError(f"the port fit did not converge: {solution.message}")
    distance = float(solution.x[0])
    if min(abs(distance - bound) for bound in DISTANCE_BOUNDS_M) < 1e-4:
        raise RefractiveError(
            f"the port distance ran to the edge of its range {DISTANCE_BOUNDS_M} m "
            f"({1000 * distance:.1f} mm): are these in-water views of this rig, taken without "
            f"moving the cameras since the air calibration?"
        )
    r = solution.fun
    sigma2 = float(r @ r) / max(r.size - len(x0), 1)
    jac = solution.jac.toarray() if hasattr(solution.jac, "toarray") else solution.jac
    covariance = np.linalg.pinv(jac.T @ jac) * sigma2
    poses = solution.x[1:].reshape(n_views, 6)
    return _Solution(
        distance_m=distance,
        sigma_m=float(np.sqrt(max(covariance[0, 0], 0.0))),
        residuals_px=r.reshape(n_views, n_points, 2),
        poses=[(p[:3].copy(), p[3:].copy()) for p in poses],
    )


def _port_fit(
    camera: CameraIntrinsics,
    corners: list[np.ndarray],
    solution: _Solution,
    names: tuple[str, ...],
    port: FlatPort,
    objects: np.ndarray,
) -> PortFit:
    squares = np.sum(solution.residuals_px**2, axis=2)
    return PortFit(
        distance_m=solution.distance_m,
        distance_sigma_m=solution.sigma_m,
        rms_px=float(np.sqrt(np.mean(squares))),
        pinhole_rms_px=_paraxial_pinhole_rms(camera, port, corners, objects),
        per_view_rms_px={
            n: float(v) for n, v in zip(names, np.sqrt(np.mean(squares, axis=1)), strict=True)
        },
    )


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
) -> float | None:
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
    return float(np.sqrt(np.mean(np.concatenate(squares)))) if squares else None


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
