"""``checkerboard-3d``: camera ↔ 3D laser from board planes (Pandey et al. 2010, seed 002 [c]).

Per view the board plane ``n . x = d`` (unit normal pointing away from the sensor, d > 0) is
found twice: in the camera from the detected corners and PnP, in the laser scan by a robust
(RANSAC, then least-squares) plane fit. Each scan's three largest planes are candidates; a
plane that recurs unchanged in half of the views or more is the static scene (a wall, the
floor), since the board moves between views, and the largest remaining candidate is the
board. With ``n_cam = R n_lidar`` and ``d_cam = d_lidar + n_cam . t`` for every view, the
rotation comes from aligning the normals (Kabsch) and the translation from a linear least
squares over the offsets; then all board points are refined together by minimising their
distances to the camera's planes (Levenberg–Marquardt). Covariance: Gauss–Newton
``s^2 (J^T J)^-1`` of that refinement plus the camera planes' error, which all points of a
view share (from 9 views on a per-view cluster sandwich, below that a pooled plane-error
model), left perturbation in the camera frame.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from camlidar.data.board_scan import BoardScanObservations
from camlidar.data.extrinsic import Extrinsic
from camlidar.data.result import CalibrationResult
from camlidar.errors import DegenerateConfigurationError, InputFormatError, InsufficientDataError
from camlidar.geometry import se3
from camlidar.methods.registry import Method, check_ranges, register

__all__ = ["board_plane_camera", "board_plane_lidar", "calibrate_checkerboard_3d"]

F64 = NDArray[np.float64]

# A view whose PnP leaves a corner farther than this from its detection is dropped.
_MAX_REPROJECTION_PX = 2.0
# Fewest views for the per-view cluster covariance (below it, a pooled plane-error model).
_MIN_VIEWS_CLUSTER_COV = 9

DEFAULTS: dict[str, Any] = {
    "ransac_threshold_m": 0.015,
    "ransac_iterations": 400,
    "points_per_view": 800,
    "seed": 0,
}
RANGES: dict[str, str] = {
    # a point's distance to the board's plane, metres
    "ransac_threshold_m": "(0, 0.5]",
    # every hypothesis is scored against up to 4000 points at once: 10^4 of them take
    # 320 MB, more would exhaust the memory
    "ransac_iterations": "[1, 10000]",
    # three points fix a plane
    "points_per_view": "[3, inf)",
    "seed": "[0, inf)",
}


def board_plane_camera(obs: BoardScanObservations, k: int) -> tuple[F64, float] | None:
    """(unit normal (3,), offset d) of view k's board in the camera frame, or None if unseen."""
    v = obs.views[k]
    grey = (v.image.grey() * 255.0).astype(np.uint8)
    b = obs.board
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH + cv2.CALIB_CB_NORMALIZE_IMAGE
    ok, corners = cv2.findChessboardCorners(grey, (b.cols, b.rows), flags)
    if not ok:
        # Squares of less than ~10 px (a board a few metres from a car's camera) often defeat
        # the detector's quad search; on a 2x enlarged copy it finds them. Pixel centres sit at
        # integers, so u = (u2 + 0.5) / 2 - 0.5 maps the copy's corners back.
        big = cv2.resize(grey, None, fx=2.0, fy=2.0, interpolation=cv2.INTER_LINEAR)
        ok, corners = cv2.findChessboardCorners(big, (b.cols, b.rows), flags)
        if not ok:
            return None
        corners = ((corners + 0.5) / 2.0 - 0.5).astype(np.float32)
    # The refinement window must stay inside the corner's own four squares, or it pulls the
    # corner towards its neighbours: half-size <= 0.4 x the smallest corner spacing.
    grid = corners.reshape(b.rows, b.cols, 2)
    spacing = min(
        float(np.linalg.norm(np.diff(grid, axis=0), axis=2).min()),
        float(np.linalg.norm(np.diff(grid, axis=1), axis=2).min()),
    )
    win = int(np.clip(0.4 * spacing, 2, 5))
    corners = cv2.cornerSubPix(
        grey,
        corners,
        (win, win),
        (-1, -1),
        (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3),
    )
    gx, gy = np.meshgrid(np.arange(b.cols), np.arange(b.rows))
    obj = np.c_[gx.ravel(), gy.ravel(), np.zeros(gx.size)] * b.square
    cam = obs.camera
    ok, rvec, tvec = cv2.solvePnP(obj, corners, np.asarray(cam.K), np.asarray(cam.dist))
    if not ok:
        return None
    # The detector now and then reports success with one corner on a neighbour's square (seen
    # on the board-3d simulator: 7 px off, the PnP plane 59 deg wrong); a good detection
    # reprojects within a few tenths of a pixel (0.3 px on the CMU sample).
    uv, _ = cv2.projectPoints(obj, rvec, tvec, np.asarray(cam.K), np.asarray(cam.dist))
    if float(np.abs(uv.reshape(-1, 2) - corners.reshape(-1, 2)).max()) > _MAX_REPROJECTION_PX:
        return None
    R = se3.matrix_from_rotvec(rvec.reshape(3))
    n = R[:, 2]
    d = float(n @ tvec.reshape(3))
    return (n, d) if d > 0 else (-n, -d)


def _plane_distance(P: F64, n: F64, d: float) -> F64:
    """(N,) signed distances of points P (N, 3) to the plane n . x = d."""
    return np.asarray(P[:, 0] * n[0] + P[:, 1] * n[1] + P[:, 2] * n[2] - d)


def board_plane_lidar(
    P: F64, threshold: float, iterations: int, rng: np.random.Generator
) -> tuple[F64, float, NDArray[np.bool_]]:
    """Largest plane of a scan: (unit normal, d > 0, (N,) inlier mask); RANSAC + SVD refit."""
    if P.shape[0] < 50:
        raise InsufficientDataError(f"scan has {P.shape[0]} points: too few for a board plane")
    sub = P[rng.choice(P.shape[0], size=min(4000, P.shape[0]), replace=False)]
    idx = rng.integers(0, sub.shape[0], size=(iterations, 3))
    a, b, c = sub[idx[:, 0]], sub[idx[:, 1]], sub[idx[:, 2]]
    n = np.cross(b - a, c - a)
    norm = np.linalg.norm(n, axis=1)
    good = norm > 1e-9
    n = n[good] / norm[good, None]
    d = np.sum(n * a[good], axis=1)
    # Written out per coordinate: numpy's threaded BLAS makes these skinny products tens of
    # times slower than plain element-wise arithmetic.
    dist = sub[:, 0:1] * n[:, 0] + sub[:, 1:2] * n[:, 1] + sub[:, 2:3] * n[:, 2] - d
    counts = (np.abs(dist) < threshold).sum(axis=0)
    best = int(np.argmax(counts))
    nb, db = n[best], float(d[best])
    for _ in range(3):  # least-squares refits on the inliers
        inl = np.abs(_plane_distance(P, nb, db)) < threshold
        X = P[inl] - P[inl].mean(axis=0)
        # normal: the scatter's eigenvector of least eigenvalue (= the SVD's last one)
        nb = np.linalg.eigh(np.einsum("ni,nj->ij", X, X))[1][:, 0]
        db = float(nb @ P[inl].mean(axis=0))
    inl = np.abs(_plane_distance(P, nb, db)) < threshold
    return (nb, db, inl) if db > 0 else (-nb, -db, inl)


def calibrate_checkerboard_3d(
    obs: BoardScanObservations, config: Mapping[str, Any], initial: CalibrationResult | None
) -> CalibrationResult:
    """Estimate ``T_cam_lidar`` from board views (see the module docstring)."""
    if not isinstance(obs, BoardScanObservations):
        raise InputFormatError(
            f"checkerboard-3d: expects board-scan data, got {type(obs).__name__}"
        )
    check_ranges(config, RANGES)  # resolve_config's check, for a config made in code
    rng = np.random.default_rng(int(config["seed"]))
    thr = float(config["ransac_threshold_m"])
    iters = int(config["ransac_iterations"])
    cands: list[list[tuple[F64, float, NDArray[np.bool_]]]] = []
    for v in obs.views:
        P = v.cloud.xyz
        free = np.ones(P.shape[0], dtype=bool)  # not an inlier of a plane found before
        search = free.copy()  # and outside a wider band around those planes
        found = []
        for _ in range(3):
            if search.sum() < 50:
                break
            n_l, d_l, _ = board_plane_lidar(P[search], thr, iters, rng)
            dist = np.abs(_plane_distance(P, n_l, d_l))
            inl = free & (dist < thr)
            found.append((n_l, d_l, inl))
            free &= ~inl
            # The next search skips a band of 3x the threshold: with range noise near the
            # threshold (a Velodyne's 2 cm against 1.5 cm) the points just outside it would
            # otherwise form a parallel slab that RANSAC returns as the next "plane".
            search &= dist >= 3.0 * thr
        cands.append(found)

    def recurs(n: F64, d: float) -> bool:
        hits = sum(
            any(float(n @ m) > np.cos(np.radians(1.0)) and abs(d - e) < 0.01 for m, e, _ in c)
            for c in cands
        )
        return hits >= max(2, len(cands) // 2)

    nc, dc, nl, dl, pts, used = [], [], [], [], [], []
    for k, v in enumerate(obs.views):
        cam_plane = board_plane_camera(obs, k)
        board = [c for c in cands[k] if not recurs(c[0], c[1])]
        if cam_plane is None or not board:
            continue
        n_l, d_l, inl = board[0]
        Q = v.cloud.xyz[inl]
        m = min(int(config["points_per_view"]), Q.shape[0])
        nc.append(cam_plane[0])
        dc.append(cam_plane[1])
        nl.append(n_l)
        dl.append(d_l)
        pts.append(Q[rng.choice(Q.shape[0], size=m, replace=False)])
        used.append(v.label)
    if len(used) < 3:
        raise InsufficientDataError(
            f"board found in {len(used)} of {len(obs.views)} views; at least 3 are needed"
        )
    Nc, Nl = np.array(nc), np.array(nl)
    sv = np.linalg.svd(Nc, compute_uv=False)
    if sv[2] < 0.05 * sv[0]:
        raise DegenerateConfigurationError(
            "board normals span less than 3 directions: tilt the board differently between views"
        )
    U, _, Vt = np.linalg.svd(Nc.T @ Nl)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    R0 = U @ D @ Vt
    t0 = np.linalg.lstsq(Nc, np.array(dc) - np.array(dl), rcond=None)[0]
    T0 = se3.make_transform(R0, t0)
    if initial is not None:
        T0 = initial.get(obs.camera.frame, obs.lidar_frame).T

    def residuals(xi: F64) -> F64:
        T = se3.se3_exp(xi) @ T0
        return np.concatenate(
            [_plane_distance(se3.transform_points(T, P), n, d)
             for P, n, d in zip(pts, nc, dc, strict=True)]
        )

    sol = least_squares(residuals, np.zeros(6), method="lm", x_scale=[0.01] * 3 + [0.01] * 3)
    T = se3.se3_exp(sol.x) @ T0
    r = sol.fun
    dof = max(r.size - 6, 1)
    s2 = float(r @ r) / dof
    J = sol.jac
    try:
        H_inv = np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        raise DegenerateConfigurationError("board planes do not constrain all 6 axes") from None
    cov = s2 * H_inv
    # All points of a view share that view's camera plane, whose error (corner detection, PnP)
    # is far larger than the laser's once averaged over hundreds of points: the points are not
    # independent, and s^2 (J^T J)^-1 would be too small by an order of magnitude (seen on the
    # board-3d simulator). With enough views, use the cluster (per-view) sandwich
    # H^-1 (sum_k g_k g_k^T) H^-1, g_k = J_k^T r_k, scaled by K / (K - 6) for the 6 fitted
    # parameters (the g_k sum to zero at the optimum).
    # With fewer views that estimate is too noisy (rank < 6 below 7 views): model the camera
    # plane error instead as one 3x3 covariance shared by the views (offset and two tilts),
    # pooled from each view's least-squares plane correction to its residuals, scaled by
    # 3K / (3K - 6), and propagated through the refinement.
    n_views = len(pts)
    ends = np.cumsum([len(P) for P in pts])
    blocks = list(zip(np.r_[0, ends[:-1]], ends, strict=True))
    if n_views >= _MIN_VIEWS_CLUSTER_COV:
        G = np.array([J[a:b].T @ r[a:b] for a, b in blocks])
        cov = cov + n_views / (n_views - 6) * H_inv @ (G.T @ G) @ H_inv
        cov_kind = (
            "per-view cluster sandwich H^-1 (sum_k g_k g_k^T) H^-1 * K/(K-6) plus "
            "s^2 (J^T J)^-1, of the point-to-plane refinement"
        )
    else:
        A, theta = [], []
        for (a, b), P, n in zip(blocks, pts, nc, strict=True):
            # centred on the board, so a view's (tilt, tilt, offset) are alike across views
            X = se3.transform_points(T, P)
            X = X - X.mean(axis=0)
            e1 = np.cross(n, np.eye(3)[int(np.argmin(np.abs(n)))])
            e1 /= np.linalg.norm(e1)
            e2 = np.cross(n, e1)
            Ak = np.column_stack([_plane_distance(X, e1, 0.0), _plane_distance(X, e2, 0.0),
                                  np.ones(len(X))])
            A.append(Ak)
            theta.append(np.linalg.lstsq(Ak, r[a:b], rcond=None)[0])
        Th = np.array(theta)
        S_plane = Th.T @ Th / n_views * (3 * n_views) / (3 * n_views - 6)
        M = np.zeros((6, 6))
        for (a, b), Ak in zip(blocks, A, strict=True):
            JA = J[a:b].T @ Ak
            M += JA @ S_plane @ JA.T
        cov = cov + H_inv @ M @ H_inv
        cov_kind = (
            "camera-plane error pooled over the views (3x3, offset and tilts) propagated "
            "through the refinement, plus s^2 (J^T J)^-1"
        )
    # The refinement chart is Exp(xi) @ T0 (xi in the camera frame); the result's covariance is
    # of a left perturbation at T: Exp(x + d) ~= Exp(J_l(x) d) Exp(x), so map it by J_l(x).
    J_l = se3.se3_left_jacobian(sol.x)
    cov = J_l @ cov @ J_l.T
    diag = {
        "cost": float(np.sqrt(np.mean(r**2))),
        "rms_point_to_plane_mm": round(float(np.sqrt(np.mean(r**2))) * 1000, 3),
        "views_used": len(used),
        "views": used,
        "iterations": int(sol.nfev),
        "converged": bool(sol.success),
        "covariance": cov_kind,
    }
    return CalibrationResult(
        "checkerboard-3d",
        (Extrinsic(T, obs.camera.frame, obs.lidar_frame, 0.5 * (cov + cov.T)),),
        diag,
        dict(config),
    )


register(
    Method(
        name="checkerboard-3d",
        summary="camera + 3D laser with a checkerboard: plane normals/offsets, then "
        "point-to-plane refinement (Pandey 2010)",
        observation_kinds=("board-scan",),
        calibrate=calibrate_checkerboard_3d,
        defaults=dict(DEFAULTS),
        scenario="board-3d",
        ranges=RANGES,
    )
)
