"""Method ``handeye``: camera ↔ LRF extrinsic from the sensors' ego-motions (seed 000, §4).

Pipeline:

1. camera motions ``A_i``: given in the data, else from the images (OpenCV features,
   essential matrix with RANSAC; metric scale solved with the extrinsic);
2. laser motions ``B_i``: given in the data, else scan matching of consecutive scans
   (generalised Hausdorff distance, eq. 16, or trimmed ICP), seeded by odometry when present;
3. closed form (eq. 8 axis, eq. 9 angle, eq. 10 translation; a planar variant when every
   motion turns about one axis);
4. nonlinear refinement of ``A X = X B`` with a covariance, an eigen-analysis of the
   information matrix that reports unobservable and weak directions (planar motion: the
   camera height above the scan plane), and optional priors that fix them.

Result: ``T_cam0_lrf`` (parent camera frame, child LRF frame).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from camlidar.data.extrinsic import Extrinsic
from camlidar.data.motion_lrf import MotionLrfObservations
from camlidar.data.result import CalibrationResult
from camlidar.errors import CalibrationError, InputFormatError, InsufficientDataError
from camlidar.geometry import se3
from camlidar.methods.registry import Method, register
from camlidar.optim.handeye_linear import solve_handeye_linear
from camlidar.optim.handeye_refine import HandEyePrior, refine_handeye

__all__ = [
    "DEFAULTS",
    "calibrate_handeye",
    "collect_laser_motions",
    "collect_motions",
    "solve_motions",
]

Array = NDArray[np.float64]

DEFAULTS: dict[str, Any] = {
    "rotation_solver": "axis-angle",
    "sigma_rotation_deg": 0.1,
    "sigma_translation_m": 0.005,
    "loss": "huber",
    "huber_scale": 3.0,
    "min_rotation_deg": 1.0,
    "unobservable_ratio": 1e-4,
    "weak_ratio": 1e-2,
    "camera_height": None,
    "camera_height_sigma": 0.001,
    "prior_xyz_rpy": None,
    "prior_sigma": None,
    "camera_motion_source": "auto",
    "laser_motion_source": "auto",
    "scan_matcher": "hausdorff",
    "k_fraction": 160.0 / 180.0,
    "stride": 1,
    "compare_opencv": False,
}
# The numeric options' ranges (registry.Method.ranges, checked by resolve_config).
RANGES: dict[str, str] = {
    "sigma_rotation_deg": "(0, inf)",
    "sigma_translation_m": "(0, inf)",
    # scipy's least_squares f_scale (the Huber threshold in whitened units)
    "huber_scale": "(0, inf)",
    # 0 keeps every motion that rotates at all; a rotation angle is at most 180 deg, so 180
    # would drop them all
    "min_rotation_deg": "[0, 180)",
    # ratios to the largest eigenvalue of the information; 0 reports none
    "unobservable_ratio": "[0, 1]",
    "weak_ratio": "[0, 1]",
    "camera_height_sigma": "(0, inf)",
    # share of the scan points each match counts (the Hausdorff matcher refuses others)
    "k_fraction": "(0, 1]",
    "stride": "[1, inf)",
}


def _check_choice(config: Mapping[str, Any], key: str, choices: tuple[str, ...]) -> str:
    v = str(config[key])
    if v not in choices:
        raise InputFormatError(f"option {key!r}: {v!r} is not one of {', '.join(choices)}")
    return v


def _stride_motions(M: Array, stride: int) -> Array:
    """Compose consecutive motions into motions over ``stride`` intervals."""
    if stride == 1:
        return M
    out = []
    for k in range(M.shape[0] - stride + 1):
        T = np.eye(4)
        for j in range(stride):
            T = T @ M[k + j]
        out.append(T)
    return np.array(out).reshape(-1, 4, 4)


def _out_of_plane(motions: Array | None) -> bool:
    """True when motions tilt the scan plane (roll or pitch > 1 deg, or lift > 1 cm)."""
    if motions is None or motions.shape[0] == 0:
        return False
    v = np.array([se3.xyz_rpy_from_transform(T) for T in motions])
    return bool(np.max(np.abs(v[:, 3:5])) > np.radians(1.0) or np.max(np.abs(v[:, 2])) > 0.01)


def collect_laser_motions(
    obs: MotionLrfObservations, config: Mapping[str, Any]
) -> tuple[Array, dict[str, Any]]:
    """Laser (fiducial) motions (M, 4, 4) over ``stride`` intervals and where they came from.

    ``laser_motion_source``: ``given`` (in the data), ``hausdorff`` / ``icp`` (scan matching,
    seeded by odometry when present), ``odometry``, or ``auto`` (given, else scan matching,
    else odometry; odometry also when it shows the scan plane tilting).
    """
    las_src = _check_choice(
        config, "laser_motion_source", ("auto", "given", "hausdorff", "icp", "odometry")
    )
    stride = int(config["stride"])
    if stride < 1:
        raise InputFormatError("option 'stride': must be at least 1")
    notes: dict[str, Any] = {}
    if las_src in ("auto", "given") and obs.laser_motions is not None:
        B = _stride_motions(np.asarray(obs.laser_motions), stride)
        notes["laser_motion_source"] = "given"
    elif las_src == "given":
        raise InsufficientDataError("laser_motion_source=given but the data has no laser motions")
    elif las_src == "odometry" or (
        las_src == "auto" and (not obs.scans or _out_of_plane(obs.odometry_motions()))
    ):
        # Scan matching sees only motion within the scan plane: with a tilting LRF the
        # odometry is the better fiducial motion (seed 000 refines it further, §4.1.2).
        odo = obs.odometry_motions()
        if odo is None:
            raise InsufficientDataError(
                "no laser motions: the data has neither laser motions, scans nor odometry"
            )
        B = _stride_motions(odo, stride)
        notes["laser_motion_source"] = "odometry"
    else:
        from camlidar.optim.scanmatch_sequence import laser_motions_from_scans

        matcher = las_src if las_src in ("hausdorff", "icp") else str(config["scan_matcher"])
        odo = obs.odometry_motions()
        guess = None if odo is None else _stride_motions(odo, stride)
        B, matches = laser_motions_from_scans(
            obs.scans, guess, matcher=matcher, k_fraction=float(config["k_fraction"]),
            stride=stride,
        )
        notes["laser_motion_source"] = f"scan matching ({matcher})" + (
            " seeded by odometry" if guess is not None else ""
        )
        notes["scan_match_inlier_rms_m"] = float(np.mean([m.inlier_rms for m in matches]))
    return B, notes


def collect_motions(
    obs: MotionLrfObservations, config: Mapping[str, Any]
) -> tuple[Array, Array, dict[str, Any]]:
    """Camera motions (M, 4, 4), laser motions (M, 4, 4) and notes on where they came from.

    Camera motions from images come up to scale; the third return value then holds
    ``camera_scale_unknown: True`` and the translations are unit vectors.
    """
    cam_src = _check_choice(config, "camera_motion_source", ("auto", "given", "images"))
    stride = int(config["stride"])
    B, notes = collect_laser_motions(obs, config)

    # Camera motions.
    if cam_src in ("auto", "given") and obs.camera_motions is not None:
        A = _stride_motions(np.asarray(obs.camera_motions), stride)
        notes["camera_motion_source"] = "given"
    elif cam_src == "given":
        raise InsufficientDataError(
            "camera_motion_source=given but the data has no camera motions"
        )
    else:
        if not obs.images:
            raise InsufficientDataError(
                "no camera motions: the data has neither camera motions nor images"
            )
        from camlidar.optim.handeye_visual_odometry import camera_motions_from_images

        A, ok, reasons = camera_motions_from_images(obs.images, obs.camera, stride=stride)
        notes["camera_motion_source"] = "images (essential matrix, scale unknown)"
        notes["camera_scale_unknown"] = True
        if int(ok.sum()) < max(2, ok.size // 2):
            raise InsufficientDataError(
                f"camera motions from images: {ok.size - int(ok.sum())} of {ok.size} image "
                f"pairs failed; first: {reasons[0]}"
            )
        if reasons:
            # A pair without a usable motion (a blank wall, motion blur) is dropped on both
            # sides rather than failing the calibration.
            notes["skipped_image_pairs"] = reasons
            if A.shape[0] == B.shape[0]:
                A, B = A[ok], B[ok]
    if A.shape[0] != B.shape[0]:
        raise InputFormatError(
            f"{A.shape[0]} camera motions but {B.shape[0]} laser motions; they must pair"
        )
    return A, B, notes


def _numbers(value: Any, n: int, key: str) -> Array:
    try:
        v = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputFormatError(f"option {key!r}: expected {n} numbers, got {value!r}") from None
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise InputFormatError(f"option {key!r}: expected {n} finite numbers, got {value!r}")
    return v


def _prior(config: Mapping[str, Any]) -> HandEyePrior:
    """The priors given in the config: ``prior_xyz_rpy`` (+ ``prior_sigma``, 6 numbers in
    metres and radians over (rho, phi) in cam0) and ``camera_height`` (+ sigma), metres."""
    T = None
    sigma = None
    if config["prior_xyz_rpy"] is not None:
        T = se3.transform_from_xyz_rpy(_numbers(config["prior_xyz_rpy"], 6, "prior_xyz_rpy"))
        if config["prior_sigma"] is not None:
            sigma = _numbers(config["prior_sigma"], 6, "prior_sigma")
    elif config["prior_sigma"] is not None:
        raise InputFormatError("option 'prior_sigma' needs 'prior_xyz_rpy'")
    h = config["camera_height"]
    height = None if h is None else float(_numbers(h, 1, "camera_height")[0])
    hs = float(_numbers(config["camera_height_sigma"], 1, "camera_height_sigma")[0])
    return HandEyePrior(T_cam0_lrf=T, sigma=sigma, camera_height=height,
                        camera_height_sigma=hs)


def solve_motions(
    A: Array,
    B: Array,
    config: Mapping[str, Any],
    T_initial: Array | None = None,
    notes: Mapping[str, Any] | None = None,
    metric_camera: bool = True,
) -> tuple[Array, Array, dict[str, Any]]:
    """Hand-eye on paired motions: ``(T_cam0_lrf, covariance (6, 6), diagnostics)``.

    ``metric_camera=False``: camera translations are directions of unknown scale.
    """
    cfg = {**DEFAULTS, **config}
    rot = _check_choice(cfg, "rotation_solver", ("axis-angle", "procrustes"))
    loss = _check_choice(cfg, "loss", ("linear", "huber"))
    min_rot = np.radians(float(cfg["min_rotation_deg"]))
    prior = _prior(cfg)  # checked before any solving, so bad options fail first
    lin = solve_handeye_linear(A, B, rotation=rot, min_rotation=min_rot,
                               metric_camera=metric_camera)
    T0 = lin.T_cam0_lrf if T_initial is None else np.asarray(T_initial, float)
    ref = refine_handeye(
        A, B, T0,
        sigma_rotation=np.radians(float(cfg["sigma_rotation_deg"])),
        sigma_translation=float(cfg["sigma_translation_m"]),
        prior=prior,
        loss=loss,
        huber_scale=float(cfg["huber_scale"]),
        unobservable_ratio=float(cfg["unobservable_ratio"]),
        weak_ratio=float(cfg["weak_ratio"]),
        metric_camera=metric_camera,
    )
    diag: dict[str, Any] = dict(notes or {})
    diag.update({
        "n_motions": int(A.shape[0]),
        "linear_rotation_method": lin.rotation_method,
        "linear_xyz_rpy": [float(v) for v in se3.xyz_rpy_from_transform(lin.T_cam0_lrf)],
        "start": "initial guess" if T_initial is not None else "closed form",
        "cost": ref.cost,
        "rms_rotation_deg": float(np.degrees(ref.rms_rotation_rad)),
        "rms_translation_m": ref.rms_translation_m,
        "iterations": ref.iterations,
        "converged": ref.converged,
        "covariance_scale": ref.covariance_scale,
        "eigenvalue_ratios": [float(v) for v in ref.eigenvalue_ratios],
        "unobservable": [d.as_dict() for d in ref.unobservable],
        "weak": [d.as_dict() for d in ref.weak],
    })
    if lin.common_axis_lrf is not None:
        diag["common_rotation_axis_lrf"] = [float(v) for v in lin.common_axis_lrf]
    if ref.unobservable:
        diag["unobservable_held_at"] = (
            "the initial guess" if T_initial is not None else "the closed-form value (zero offset)"
        )
        diag["note"] = (
            "the motions do not determine: " + "; ".join(d.name for d in ref.unobservable)
            + ". Its value is not estimated (variance inflated); give camera_height or a "
            "prior (prior_xyz_rpy, prior_sigma) to fix it."
        )
    if cfg["compare_opencv"] and metric_camera:
        from camlidar.optim.handeye_opencv import OPENCV_HANDEYE_METHODS, solve_handeye_opencv

        cmp: dict[str, Any] = {}
        for name in OPENCV_HANDEYE_METHODS:
            try:
                T = solve_handeye_opencv(A, B, name)
                cmp[name] = [float(v) for v in se3.xyz_rpy_from_transform(T)]
            except Exception as exc:  # OpenCV raises cv2.error on degenerate input
                cmp[name] = f"failed: {str(exc).strip().splitlines()[-1][:120]}"
        diag["opencv_xyz_rpy"] = cmp
    return ref.T_cam0_lrf, ref.covariance, diag


def calibrate_handeye(
    observations: Any, config: Mapping[str, Any], initial: CalibrationResult | None
) -> CalibrationResult:
    """Registered entry point: see the module docstring."""
    if not isinstance(observations, MotionLrfObservations):
        raise InputFormatError("handeye calibrates motion-lrf data")
    obs = observations
    A, B, notes = collect_motions(obs, config)
    T_init = None
    if initial is not None:
        T_init = initial.get(obs.camera_frame, obs.lrf_frame).T
    metric = not notes.get("camera_scale_unknown", False)
    T, cov, diag = solve_motions(A, B, config, T_init, notes, metric_camera=metric)
    if not np.all(np.isfinite(T)) or not np.all(np.isfinite(cov)):
        raise CalibrationError("handeye: the solution is not finite")
    ext = Extrinsic(T, obs.camera_frame, obs.lrf_frame, cov)
    return CalibrationResult("handeye", (ext,), diag, dict(config))


register(
    Method(
        name="handeye",
        summary="camera-LRF extrinsic from ego-motions, AX = XB (seed 000 §4, eq. 8-10)",
        observation_kinds=("motion-lrf",),
        calibrate=calibrate_handeye,
        defaults=DEFAULTS,
        scenario="motion-lrf",
        demo_config={},
        ranges=RANGES,
    )
)
