"""Shared steps of the camera ↔ 2D LRF target methods.

From ``LrfTargetObservations`` to per-snapshot features (target pose from the corners, the
target's returns in the scan), the point-to-plane linear system, the result assembly with
covariance, and the weak-direction report that tells the user where to put the next snapshot.

Linear point-to-plane system: a return ``p = (x, y, 0)`` of the LRF on a plane ``n · P = d``
(camera frame) satisfies ``n · (x r1 + y r2 + t) = d`` with ``r1, r2`` the first two columns of
``R`` and ``t`` of ``T_cam_lrf``: linear in ``h = (r1, r2, t)`` (9 unknowns). The returns of
one board lie on a line ``c + s u`` of the scan, so a board contributes two rows
(``n · H [c; 1] = d`` and ``n · H [u; 0] = 0``, weighted like the sum over its points); a scan
exit point ``e`` on a known edge ``A + s D`` of the board adds ``m · H [e; 1] = m · A`` with
``m = n × D`` the in-plane normal of the edge.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from camlidar.data.extrinsic import Extrinsic
from camlidar.data.lrf_target import LrfTargetObservations
from camlidar.data.result import CalibrationResult
from camlidar.data.sensors import LaserScan
from camlidar.errors import (
    CalibrationError,
    DegenerateConfigurationError,
    InputFormatError,
    InsufficientDataError,
)
from camlidar.geometry.se3 import adjoint, inverse, make_transform
from camlidar.optim.lrf_bundle import (
    BundleResult,
    BundleSnapshot,
    _residuals_snapshot,
    refine_bundle,
)
from camlidar.targets.board_pose import (
    TargetPose,
    board_planes_camera,
    detect_target_corners,
    estimate_target_pose,
)
from camlidar.targets.model import BoardTarget
from camlidar.targets.scan_lines import (
    VScanFeatures,
    find_board_in_scan,
    find_vtarget_in_scan,
)

__all__ = [
    "SNAPSHOT_DEFAULTS",
    "SNAPSHOT_RANGES",
    "PreparedSnapshot",
    "bundle_snapshot",
    "candidate_cost",
    "kabsch",
    "linear_solve",
    "make_result",
    "orthonormal_from_columns",
    "prepare_snapshots",
    "refine_prepared",
    "split_at_ridge",
    "weak_directions",
    "worst_sigmas",
]

Array = NDArray[np.float64]

# Config keys every target method reads: snapshot preparation (prepare_snapshots), the
# refinement (refine_prepared) and the conditioning report (make_result).
SNAPSHOT_DEFAULTS: dict[str, Any] = {
    "skip_bad_snapshots": True,
    "line_tolerance": None,
    "lrf_upside_down": False,
    "image_upside_down": False,
    "scale_covariance": True,
    "max_sigma_m": 0.25,
    "max_sigma_deg": 10.0,
}
# Ranges of the numeric options above (registry.Method.ranges).
SNAPSHOT_RANGES: dict[str, str] = {
    "line_tolerance": "(0, inf)",  # metres; None: from the range noise
    "max_sigma_m": "(0, inf)",
    "max_sigma_deg": "(0, 180]",
}


@dataclass(frozen=True, eq=False)
class PreparedSnapshot:
    """Features of one usable snapshot.

    Attributes:
        label: snapshot label.
        pose: target pose from its corners (camera frame) with covariance.
        X_target: (M, 3) target-frame corners used; uv: (M, 2) their pixels.
        bearings, ranges: per board, the returns on that board (rad, m).
        points: per board, (K, 2) LRF xy of those returns.
        vscan: V-target scan features (outer exit points), or ``None``.
    """

    label: str
    pose: TargetPose
    X_target: Array
    uv: Array
    bearings: tuple[Array, ...]
    ranges: tuple[Array, ...]
    points: tuple[Array, ...]
    vscan: VScanFeatures | None


def _check_target(obs: Any, kind: str) -> BoardTarget:
    if not isinstance(obs, LrfTargetObservations):
        raise InputFormatError(
            f"expected lrf-target observations, got {type(obs).__name__}"
        )
    target = obs.target
    ok = kind == "any" or (isinstance(target, BoardTarget) and target.kind == kind)
    if not isinstance(target, BoardTarget) or not ok:
        got = getattr(target, "kind", type(target).__name__)
        raise InputFormatError(
            f"this method needs a {kind} target; the dataset's target is {got!r} "
            "(pass the right target file or method)"
        )
    return target


def prepare_snapshots(
    obs: LrfTargetObservations,
    kind: str,
    config: Mapping[str, Any],
) -> tuple[list[PreparedSnapshot], list[str]]:
    """Features of every snapshot; returns (usable snapshots, skipped 'label: reason' notes).

    ``kind`` is the target kind the method needs, or ``"any"`` (every board of every snapshot
    is then one plane–line correspondence).

    A snapshot whose board or scan segment cannot be found is skipped when
    ``config['skip_bad_snapshots']`` and the reason recorded; otherwise the error propagates.
    """
    target = _check_target(obs, kind)
    X_all, _ = target.corners_target()
    out: list[PreparedSnapshot] = []
    skipped: list[str] = []
    upside = bool(config.get("lrf_upside_down", False))
    tol = config.get("line_tolerance")  # metres; None: 4 x range noise, at least 2 cm
    window = config.get("bearing_window_deg")
    for i, snap in enumerate(obs.snapshots):
        label = snap.label or str(i)
        try:
            if np.any(np.isnan(snap.scan.ranges)) and not np.any(snap.scan.valid):
                raise InsufficientDataError("the scan has no valid return")
            if snap.corners_uv is not None and snap.corner_ids is not None:
                uv, ids = snap.corners_uv, snap.corner_ids
                if ids.max(initial=-1) >= len(X_all):
                    raise InputFormatError(
                        "corner ids exceed the target's corner count: wrong target file?"
                    )
            else:
                assert snap.image is not None
                uv, ids = detect_target_corners(
                    snap.image, target, obs.camera, not config.get("image_upside_down", False)
                )
            pose = estimate_target_pose(obs.camera, X_all[ids], uv, obs.pixel_sigma)
            scan = snap.scan
            vs = None
            beams: tuple[NDArray[np.int64], ...]
            if target.kind == "vtarget":
                vs = find_vtarget_in_scan(
                    scan, target, obs.range_sigma, tol=tol, upside_down=upside
                )
                vs = dataclasses.replace(vs, beams=split_at_ridge(scan, vs, obs.range_sigma))
                beams = vs.beams
            else:
                bw = None
                if window is not None:
                    bw = (math.radians(window[0]), math.radians(window[1]))
                feats = find_board_in_scan(
                    scan, target, obs.range_sigma, tol=tol, bearing_window=bw
                )
                beams = (feats.beams,)
            th = tuple(scan.angles[b] for b in beams)
            rg = tuple(scan.ranges[b] for b in beams)
            pts = tuple(
                np.column_stack([r * np.cos(a), r * np.sin(a)])
                for a, r in zip(th, rg, strict=True)
            )
            out.append(PreparedSnapshot(label, pose, X_all[ids], uv, th, rg, pts, vs))
        except DegenerateConfigurationError:
            raise
        except CalibrationError as exc:
            if not config.get("skip_bad_snapshots", True) or len(obs.snapshots) == 1:
                raise type(exc)(f"snapshot {label}: {exc}") from None
            skipped.append(f"{label}: {exc}")
    return out, skipped


def _tls_line(P: Array) -> tuple[Array, Array, Array]:
    """TLS line of (K, 2) points: (centroid, unit direction, positions along it)."""
    c = P.mean(axis=0)
    _, _, Vt = np.linalg.svd(P - c, full_matrices=False)
    u = Vt[0]
    return c, u, (P - c) @ u


def split_at_ridge(
    scan: LaserScan,
    vs: VScanFeatures,
    range_sigma: float,
    gate: float = 4.0,
    passes: int = 2,
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """The V's returns assigned to its two boards by their bearing relative to the ridge.

    Beams at smaller bearing than the ridge point ``J`` (the two wings' lines intersected) hit
    one board, the others the other board: the V opens toward the sensor, so no board hides
    the other. Only the beams within the bearing uncertainty of ``J`` (three sigma of its
    position across the beam, propagated from the two line fits, and at least one beam step)
    are left out. Assigning by bearing, not by which line a return lies nearer, matters: a
    test on each return's own residual (such as leaving out the returns within a few sigma
    of the *other* wing's line) keeps near the ridge only the returns whose noise happens to
    pull them toward the sensor, which tilts both lines there. With 10 snapshots at 30 mm
    that bias moved the extrinsic 1.5 mm in height (mean NEES 7.3 against 6.3 with the true
    assignment, 100 draws). A return between the wings' outer ends that lies more than
    ``gate`` sigma from its board's line is an outlier and left out (a symmetric test).

    Args:
        scan: the scan; vs: its V-target features (``vs.beams`` the first assignment, whose
            outer ends are kept); range_sigma: stated range noise (m).

    Returns:
        (beams of board 0, beams of board 1), in beam order; ``vs.beams`` unchanged when the
        split leaves a board with fewer than six returns.
    """
    b0, b1 = (np.asarray(b, dtype=np.int64) for b in vs.beams)
    # sides by bearing, not beam index: a scanner may list its beams clockwise
    low_first = float(np.mean(scan.angles[b0])) < float(np.mean(scan.angles[b1]))
    lo_set, hi_set = (b0, b1) if low_first else (b1, b0)
    valid = scan.valid
    both = np.concatenate([b0, b1])
    cand = np.arange(int(both.min()), int(both.max()) + 1)
    cand = cand[valid[cand]]
    th = scan.angles[cand]
    P = np.column_stack([scan.ranges[cand] * np.cos(th), scan.ranges[cand] * np.sin(th)])
    u = np.column_stack([np.cos(th), np.sin(th)])
    step = float(np.median(np.abs(np.diff(scan.angles))))
    pos = {int(b): i for i, b in enumerate(cand)}
    sets = [np.array([pos[int(b)] for b in lo_set]), np.array([pos[int(b)] for b in hi_set])]
    for _ in range(passes):
        fits = [_tls_line(P[s]) for s in sets]
        normals = [np.array([-d[1], d[0]]) for _, d, _ in fits]
        N = np.array(normals)
        if abs(float(np.linalg.det(N))) < 1e-6:
            return vs.beams  # parallel wings: leave the first assignment
        offs = np.array([n @ c for n, (c, _, _) in zip(normals, fits, strict=True)])
        J = np.linalg.solve(N, offs)
        # J's covariance from each line's offset at J (centroid offset + direction error)
        var = []
        for (c, d, sp), n, s in zip(fits, normals, sets, strict=True):
            r = (P[s] - c) @ n
            inc = np.maximum(np.abs(u[s] @ n), 0.05)
            sig = max(1.4826 * float(np.median(np.abs(r / inc))), range_sigma) * float(
                np.median(inc)
            )
            sj = float(d @ (J - c))
            var.append(sig**2 * (1.0 / len(s) + sj**2 / max(float(sp @ sp), 1e-12)))
        Ni = np.linalg.inv(N)
        C_J = Ni @ np.diag(var) @ Ni.T
        rho = float(np.hypot(*J))
        across = np.array([-J[1], J[0]]) / max(rho, 1e-9)
        th_J = math.atan2(J[1], J[0])
        half = max(step, 3.0 * math.sqrt(max(float(across @ C_J @ across), 0.0)) / max(rho, 1e-9))
        new = []
        for side, ((c, _, _), n, s) in enumerate(zip(fits, normals, sets, strict=True)):
            inside = th < th_J - half if side == 0 else th > th_J + half
            r = (P - c) @ n
            inc = np.maximum(np.abs(u @ n), 0.05)
            sig = max(1.4826 * float(np.median(np.abs(r[s] / inc[s]))), range_sigma)
            new.append(np.flatnonzero(inside & (np.abs(r) <= gate * sig * inc)))
        if min(len(x) for x in new) < 6:
            return vs.beams
        sets = new
    lo_b, hi_b = cand[sets[0]], cand[sets[1]]
    return (lo_b, hi_b) if low_first else (hi_b, lo_b)


def bundle_snapshot(
    p: PreparedSnapshot, target: BoardTarget, use_edges: bool
) -> BundleSnapshot:
    """The refinement's view of a prepared snapshot."""
    planes = [b.plane_target() for b in target.boards]
    edges, e_pts, e_sig = [], [], []
    if use_edges and p.vscan is not None:
        for k in range(len(target.boards)):
            edges.append(target.outer_edge_target(k))
            e_pts.append(p.vscan.outer_points[k])
            e_sig.append(p.vscan.bearing_sigma[k])
    return BundleSnapshot(
        X_target=p.X_target,
        uv=p.uv,
        planes_target=planes,
        bearings=p.bearings,
        ranges=p.ranges,
        T_cam_target=p.pose.T_cam_target,
        edges_target=edges,
        edge_points=np.array(e_pts).reshape(-1, 2),
        edge_sigma=np.array(e_sig),
    )


def refine_prepared(
    obs: LrfTargetObservations,
    prepared: Sequence[PreparedSnapshot],
    T0: Array,
    cfg: Mapping[str, Any],
    use_edges: bool = False,
) -> BundleResult:
    """Joint refinement of ``T_cam_lrf`` over the prepared snapshots, started at ``T0`` (4, 4)."""
    bsnaps = [bundle_snapshot(p, obs.target, use_edges) for p in prepared]
    return refine_bundle(
        bsnaps,
        obs.camera,
        T0,
        obs.pixel_sigma,
        obs.range_sigma,
        scale_by_residual=bool(cfg["scale_covariance"]),
    )


def system_rows(
    p: PreparedSnapshot, target: BoardTarget, range_sigma: float, use_edges: bool
) -> tuple[Array, Array]:
    """Weighted rows ``A h = b`` (h = r1, r2, t) of one snapshot's point-to-plane constraints."""
    rows, rhs = [], []
    for (n, d), P in zip(board_planes_camera(target, p.pose.T_cam_target), p.points, strict=True):
        c, u, s = _tls_line(P)
        w0 = math.sqrt(len(P)) / range_sigma
        w1 = math.sqrt(float(s @ s)) / range_sigma
        rows.append(w0 * np.concatenate([c[0] * n, c[1] * n, n]))
        rhs.append(w0 * d)
        rows.append(w1 * np.concatenate([u[0] * n, u[1] * n, np.zeros(3)]))
        rhs.append(0.0)
    if use_edges and p.vscan is not None:
        T = p.pose.T_cam_target
        for k, (n, _) in enumerate(board_planes_camera(target, T)):
            A_t, B_t = target.outer_edge_target(k)
            A = T[:3, :3] @ A_t + T[:3, 3]
            D = T[:3, :3] @ (B_t - A_t)
            m = _cross3(n, D)
            m /= np.linalg.norm(m)
            e = p.vscan.outer_points[k]
            w = 1.0 / float(p.vscan.outer_sigma[k])
            rows.append(w * np.concatenate([e[0] * m, e[1] * m, m]))
            rhs.append(w * float(m @ A))
    return np.array(rows), np.array(rhs)


def _cross3(a: Array, b: Array) -> Array:
    """Cross product of two (3,) vectors (np.cross is slow on single vectors)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def orthonormal_from_columns(r1: Array, r2: Array) -> Array:
    """Closest rotation whose first two columns match (r1, r2) in the Frobenius sense."""
    U, _, Vt = np.linalg.svd(np.column_stack([r1, r2]), full_matrices=False)
    Q = U @ Vt
    return np.column_stack([Q[:, 0], Q[:, 1], _cross3(Q[:, 0], Q[:, 1])])


def linear_solve(A: Array, b: Array) -> Array | None:
    """``T_cam_lrf`` from the full-rank linear system (None when rank < 9).

    ``h`` by least squares, ``R`` the closest rotation to its first two columns, then ``t``
    by least squares with ``R`` fixed.
    """
    if A.shape[0] < 9:
        return None
    s = np.linalg.svd(A, compute_uv=False)
    if s[-1] <= 1e-9 * s[0]:
        return None
    h = np.asarray(np.linalg.lstsq(A, b, rcond=None)[0], dtype=np.float64)
    R = orthonormal_from_columns(h[0:3], h[3:6])
    rr = np.concatenate([R[:, 0], R[:, 1]])
    t, *_ = np.linalg.lstsq(A[:, 6:], b - A[:, :6] @ rr, rcond=None)
    return make_transform(R, t)


def kabsch(P_src: Array, P_dst: Array) -> Array:
    """Rigid ``T`` with ``T @ P_src ~= P_dst`` for (N, 3) point sets (least squares)."""
    cs, cd = P_src.mean(axis=0), P_dst.mean(axis=0)
    Hm = (P_src - cs).T @ (P_dst - cd)
    U, _, Vt = np.linalg.svd(Hm)
    D = np.diag([1.0, 1.0, float(np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0)])
    R = Vt.T @ D @ U.T
    return make_transform(R, cd - R @ cs)


def candidate_cost(
    snaps: Sequence[BundleSnapshot], camera: Any, T_cam_lrf: Array, range_sigma: float
) -> float:
    """Whitened laser (+ edge) cost of a candidate with the target poses held fixed."""
    total = 0.0
    for s in snaps:
        _, rl, re = _residuals_snapshot(
            s, camera, T_cam_lrf, s.T_cam_target, 1.0, range_sigma, True
        )
        r = np.concatenate([rl, re])
        if not np.all(np.isfinite(r)):
            return math.inf
        total += float(r @ r)
    return total


_AXES = (
    "x (forward)",
    "y (left)",
    "z (height)",
    "roll (about x)",
    "pitch (about y)",
    "yaw (about z)",
)
_ADVICE = {
    2: "height of the scan plane is weak: take the next snapshot with the target tilted "
    "(lean it 15-30 deg toward or away from the sensors) or at another height, so the scan "
    "crosses the boards at a different place",
    3: "roll of the scan plane is weak: take snapshots with the target to the left and to the "
    "right of the scanner (and turned to face it)",
    4: "pitch of the scan plane is weak: take snapshots with the target near (1.5 m) and far "
    "(3 m), or tilt it",
    0: "forward offset is weak: turn the target (yaw +-30 deg) between snapshots",
    1: "sideways offset is weak: turn the target (yaw +-30 deg) between snapshots",
    5: "yaw is weak: place the target at different bearings across the field of view",
}


def weak_directions(T_cam_lrf: Array, cov_cam: Array) -> dict[str, Any]:
    """Per-axis sigmas in the LRF frame, the weakest direction, and advice for the next shot.

    The covariance (left perturbation in the camera frame) is moved to the LRF frame with the
    adjoint, where z and roll/pitch are the out-of-plane directions of the scan.
    """
    Ad = adjoint(inverse(T_cam_lrf))
    C = Ad @ cov_cam @ Ad.T
    sig = np.sqrt(np.clip(np.diag(C), 0.0, None))
    w, V = np.linalg.eigh(0.5 * (C + C.T))
    v = V[:, -1]
    axis = int(np.argmax(np.abs(v)))
    # compare translation (m) and rotation (rad) through a 1 m lever arm
    ratio_t = sig[2] / max(float(np.median(sig[:2])), 1e-12)
    ratio_r = max(sig[3], sig[4]) / max(float(sig[5]), 1e-12)
    advice = []
    if ratio_t > 3.0:
        advice.append(_ADVICE[2])
    if ratio_r > 3.0:
        advice.append(_ADVICE[3] if sig[3] >= sig[4] else _ADVICE[4])
    if not advice:
        advice.append("no direction stands out; more snapshots at varied poses shrink all sigmas")
    return {
        "sigma_lrf_frame": {
            "x_mm": float(sig[0] * 1e3),
            "y_mm": float(sig[1] * 1e3),
            "z_mm": float(sig[2] * 1e3),
            "roll_deg": float(math.degrees(sig[3])),
            "pitch_deg": float(math.degrees(sig[4])),
            "yaw_deg": float(math.degrees(sig[5])),
        },
        "weakest_direction_lrf": [float(x) for x in v],
        "weakest_axis": _AXES[axis],
        "weakest_sigma": float(math.sqrt(max(w[-1], 0.0))),
        "guidance": advice,
    }


def worst_sigmas(T_cam_lrf: Array, covs: Array) -> tuple[float, float]:
    """Largest translation (m) and rotation (deg) sigma in the LRF frame over (k, 6, 6) covs
    (left perturbations at ``T_cam_lrf`` (4, 4)); infinite when any is not finite."""
    if not np.all(np.isfinite(covs)):
        return math.inf, math.inf
    Ad = adjoint(inverse(T_cam_lrf))
    C = np.einsum("ij,kjl,ml->kim", Ad, covs, Ad)
    sig = np.sqrt(np.clip(np.diagonal(C, axis1=1, axis2=2), 0.0, None))
    return float(np.max(sig[:, :3])), math.degrees(float(np.max(sig[:, 3:])))


def check_conditioning(
    T_cam_lrf: Array,
    cov_cam: Array,
    max_sigma_m: float,
    max_sigma_deg: float,
    nearby_covs: Array | None = None,
) -> dict[str, Any]:
    """Weak-direction report; raises DegenerateConfigurationError when a sigma is too big.

    ``nearby_covs`` (k, 6, 6): covariances evaluated within one sigma of the estimate
    (:func:`camlidar.optim.lrf_bundle.sigma_point_covariances`). Where the model is strongly
    nonlinear the covariance at the estimate understates the uncertainty just where the
    estimate is off (one snapshot at 20 mm of range noise: 0.55-0.9 of the bound at the truth
    in the draws that passed), so the test takes the largest sigma over all of them.
    """
    if not np.all(np.isfinite(cov_cam)):
        raise DegenerateConfigurationError(
            "the snapshots do not determine the extrinsic (the covariance is not finite)"
        )
    rep = weak_directions(T_cam_lrf, cov_cam)
    s = rep["sigma_lrf_frame"]
    t_worst = max(s["x_mm"], s["y_mm"], s["z_mm"]) / 1e3
    r_worst = max(s["roll_deg"], s["pitch_deg"], s["yaw_deg"])
    near = ""
    if nearby_covs is not None and len(nearby_covs):
        t_near, r_near = worst_sigmas(T_cam_lrf, nearby_covs)
        if not (math.isfinite(t_near) and math.isfinite(r_near)):
            near = ", and singular information within one sigma of the estimate"
        elif t_near > t_worst or r_near > r_worst:
            near = (
                f", up to {t_near * 1e3:.0f} mm / {r_near:.1f} deg within one sigma of the "
                "estimate (the model is strongly nonlinear there)"
            )
            rep["sigma_within_1sigma_worst"] = {
                "trans_mm": float(t_near * 1e3),
                "rot_deg": float(r_near),
            }
        t_worst, r_worst = max(t_worst, t_near), max(r_worst, r_near)
    if t_worst > max_sigma_m or r_worst > max_sigma_deg:
        raise DegenerateConfigurationError(
            "the snapshots leave the extrinsic nearly undetermined (1-sigma "
            f"{max(s['x_mm'], s['y_mm'], s['z_mm']):.0f} mm / "
            f"{max(s['roll_deg'], s['pitch_deg'], s['yaw_deg']):.1f} deg{near}, limits "
            f"{max_sigma_m * 1e3:.0f} mm / {max_sigma_deg:.0f} deg; weakest: "
            f"{rep['weakest_axis']}); " + "; ".join(rep["guidance"])
        )
    return rep


def make_result(
    method: str,
    obs: LrfTargetObservations,
    bundle: BundleResult,
    config: Mapping[str, Any],
    extra: Mapping[str, Any],
) -> CalibrationResult:
    """The CalibrationResult of a refined bundle, with residual statistics and advice."""
    rep = check_conditioning(
        bundle.T_cam_lrf,
        bundle.covariance,
        float(config.get("max_sigma_m", 0.25)),
        float(config.get("max_sigma_deg", 10.0)),
        bundle.extra.get("sigma_point_covariances"),
    )
    e = Extrinsic(bundle.T_cam_lrf, obs.camera_frame, obs.lrf_frame, bundle.covariance)
    diag: dict[str, Any] = {
        "cost": bundle.cost,
        "iterations": bundle.iterations,
        "converged": bundle.converged,
        "variance_factor": bundle.variance_factor,
        "laser_rms_m": bundle.laser_rms,
        "corner_rms_px": bundle.corner_rms,
        "n_residuals": bundle.n_residuals,
        "nonlinearity": float(bundle.extra.get("nonlinearity", 0.0)),
        **rep,
        **dict(extra),
    }
    if not math.isnan(bundle.edge_rms):
        diag["edge_rms_sigma"] = bundle.edge_rms
    return CalibrationResult(method, (e,), diag, dict(config))
