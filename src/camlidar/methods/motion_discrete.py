"""Method ``motion-discrete``: the discrete epipolar method of seed 000 (§4.1, eq. 13–17).

Needs images (with the camera model) and a fiducial motion source (laser motions, scans or
odometry). Pipeline:

1. fiducial motions between consecutive frames: given laser motions, scan matching (eq. 16)
   or odometry (``laser_motion_source``, as for ``handeye``);
2. a starting extrinsic: the ``initial`` result, else ``prior_xyz_rpy``, else ``handeye`` on
   the same data (camera motions from the images, scale from the laser);
3. image correspondences (Shi–Tomasi + Lucas–Kanade checked forward and backward, RANSAC on
   the essential matrix) for image pairs ``pair_steps`` frames apart. Image ``b`` is first
   warped by the camera rotation that the start and the fiducial motions predict
   (``predict_rotation``), so the translational tracker only follows the parallax.
   Optionally (``track_max_residual`` = k, off by default) tracks whose Lucas–Kanade patch
   residual exceeds k x the pair's median are dropped: patches straddling a depth edge;
4. ``scheme="joint"`` (default) solves for ``X`` and every per-step fiducial motion in one
   least squares: eq. 15 over all pairs (a pair several frames apart is tied to the
   product of its steps' motions) plus each step's measurement (scan match / odometry)
   weighed by ``fiducial_sigma_*``; the image noise of each pair is estimated from its
   residuals (``estimate_sigma``), and so is the fiducial noise (``estimate_fiducial_sigma``:
   variance-component estimation from the fiducial residuals and their redundancy, starting
   from ``fiducial_sigma_*``, never below ``fiducial_sigma_floor_*``), and so is a variance
   factor of the image pairs' camera motions (``estimate_image_scale``: the motion each
   pair alone would fit against the joint solution's, over their redundancy; the tracking
   errors of a pair share a part that its point residuals do not show, so the pairs are
   less certain than independent points say). Pairs further apart
   see larger rotations and longer baselines, which is what pins the extrinsic down: a
   short step's rotation axis and the camera's direction of travel are poorly determined
   (the bas-relief ambiguity of short baselines). ``scheme="alternate"``: the seed's
   iterative scheme (§4.1.2) on consecutive pairs, ``X`` by the symmetric epipolar
   distance (eq. 15), then each fiducial motion by eq. 17 (epipolar residual + ``alpha`` x
   ranked Hausdorff distance of its scans + a weak odometry prior), until ``X`` settles; it
   lets ``X`` absorb the fiducial motions' errors, which the joint solve weighs. The joint
   solve's epipolar distances enter through ``epipolar_loss`` (Huber, default, or Cauchy)
   at ``epipolar_loss_scale`` standard deviations of the pair's distances. The covariance
   of ``X`` is cluster-robust (``covariance="sandwich"``: the pairs grouped by their first
   frame, never below the model's); ``"jackknife"`` counts each group by its leave-one-out
   influence on ``X``, and ``covariance_lag`` (0 default; a number of frames, or ``"auto"``:
   the largest pair step) takes groups that many frames apart as correlated (lag window);
5. optionally (``retrack``) the correspondences are tracked again with the rotations the
   solution predicts, and the joint solve repeated.

Planar robot motion leaves the camera height unobservable: it is reported, held at the
starting value with a huge variance, or fixed by ``camera_height`` / a prior.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from camlidar.data.extrinsic import Extrinsic
from camlidar.data.motion_lrf import MotionLrfObservations
from camlidar.data.result import CalibrationResult
from camlidar.errors import InputFormatError, InsufficientDataError
from camlidar.geometry import se3
from camlidar.methods import handeye
from camlidar.methods.registry import Method, register

__all__ = [
    "DEFAULTS",
    "DiscreteSetup",
    "calibrate_motion_discrete",
    "discrete_setup",
    "epipolar_objective",
    "track_pairs",
]

DEFAULTS: dict[str, Any] = {
    "scheme": "joint",
    "pair_steps": [1, 2, 3],
    "sigma_px": 0.5,
    "estimate_sigma": True,
    "covariance": "sandwich",
    # Lag window of the sandwich over the pairs' first frames (steps): None or 0 (off), a
    # whole number, or "auto" (the largest of pair_steps: the pairs whose first frames are
    # that close share an image).
    "covariance_lag": None,
    "fiducial_sigma_m": 0.005,
    "fiducial_sigma_deg": 0.1,
    "estimate_fiducial_sigma": True,
    "estimate_image_scale": True,
    "fiducial_sigma_floor_m": 0.0002,
    "fiducial_sigma_floor_deg": 0.005,
    "laser_motion_source": "auto",
    "scan_matcher": "hausdorff",
    "k_fraction": 160.0 / 180.0,
    "stride": 1,
    "predict_rotation": True,
    "track_window": 15,
    "track_fb_px": 0.25,
    # None, or k: drop tracks whose Lucas-Kanade residual exceeds k x the pair's median.
    "track_max_residual": None,
    # Refine every track under an affine patch warp (track_features(affine=True)): follows
    # the shear and scale between views that translational patches cannot; about 3x the
    # tracking time. Off: not better on every seed (docs/motion.md).
    "track_affine": False,
    # None, or a radius r (px): re-fit every track under the patch warp that its neighbours'
    # flow within ~r px gives (track_features(local_affine_px=r)). Off: docs/motion.md.
    "track_local_affine": None,
    # Robust loss of the joint solve's epipolar distances ("huber" or "cauchy") and its
    # threshold / scale in standard deviations of a pair's distances.
    "epipolar_loss": "huber",
    "epipolar_loss_scale": 3.0,
    "max_corners": 2000,
    "corner_quality": 0.003,
    "corner_distance": 5.0,
    "retrack": False,
    "alpha": 100.0,
    "max_iterations": 5,
    "refine_motions": True,
    "odometry_sigma_m": 0.02,
    "odometry_sigma_deg": 1.0,
    "camera_height": None,
    "camera_height_sigma": 0.001,
    "prior_xyz_rpy": None,
    "prior_sigma": None,
}
# The numeric options' ranges (registry.Method.ranges, checked by resolve_config); the
# options passed on to the hand-eye start share handeye's.
RANGES: dict[str, str] = {
    "sigma_px": "(0, inf)",
    "fiducial_sigma_m": "(0, inf)",
    "fiducial_sigma_deg": "(0, inf)",
    # floors of the per-step sigmas: beyond a metre or 45 deg the weights lose every digit
    # of the information matrix (a LinAlgError at 10^7)
    "fiducial_sigma_floor_m": "(0, 1]",
    "fiducial_sigma_floor_deg": "(0, 45]",
    "k_fraction": handeye.RANGES["k_fraction"],
    "stride": handeye.RANGES["stride"],
    # cv2.calcOpticalFlowPyrLK asserts a window above 2 px; a huge one exhausts its memory
    "track_window": "[3, 255]",
    # tracks are kept below this forward-backward disagreement: 0 keeps none
    "track_fb_px": "(0, inf)",
    "epipolar_loss_scale": "(0, inf)",
    # cv2.goodFeaturesToTrack: maxCorners 0 is no limit, qualityLevel (relative to the best
    # corner) > 0, minDistance >= 0; it asserts on the others
    "max_corners": "[0, inf)",
    "corner_quality": "(0, 1]",
    "corner_distance": "[0, inf)",
    # 0 drops the Hausdorff term of eq. 17
    "alpha": "[0, inf)",
    "max_iterations": "[1, inf)",
    "odometry_sigma_m": "(0, inf)",
    "odometry_sigma_deg": "(0, inf)",
    "camera_height_sigma": handeye.RANGES["camera_height_sigma"],
}


def _pair_steps(value: Any) -> list[int]:
    try:
        steps = sorted({int(v) for v in np.atleast_1d(np.asarray(value, dtype=float))})
    except (TypeError, ValueError):
        raise InputFormatError(
            f"option 'pair_steps': expected a list of positive integers, got {value!r}"
        ) from None
    if not steps or steps[0] < 1:
        raise InputFormatError(
            f"option 'pair_steps': expected positive integers (frames apart), got {value!r}"
        )
    return steps


def _fiducial_sigmas(cfg: Mapping[str, Any]) -> tuple[tuple[float, float], tuple[float, float]]:
    """``(fiducial_sigma, fiducial_sigma_floor)``, each (metres, radians), checked."""
    names = ("fiducial_sigma_m", "fiducial_sigma_deg", "fiducial_sigma_floor_m",
             "fiducial_sigma_floor_deg")
    vals = []
    for name in names:
        try:
            v = float(cfg[name])
        except (TypeError, ValueError):
            v = float("nan")
        if not (np.isfinite(v) and v > 0):
            raise InputFormatError(f"option {name!r}: must be a positive number, got {cfg[name]!r}")
        vals.append(v)
    return (vals[0], float(np.radians(vals[1]))), (vals[2], float(np.radians(vals[3])))


def _number_above(value: Any, lo: float) -> float | None:
    """``value`` as a finite float above ``lo``, else ``None``."""
    try:
        k = float(value)
    except (TypeError, ValueError):
        return None
    return k if np.isfinite(k) and k > lo else None


def _track_max_residual(cfg: Mapping[str, Any]) -> float | None:
    """Option ``track_max_residual``: ``None`` (off) or a factor > 1 on the median residual."""
    value = cfg["track_max_residual"]
    if value is None:
        return None
    k = _number_above(value, 1.0)
    if k is None:
        raise InputFormatError(
            "option 'track_max_residual': expected null (off) or a number above 1 (a factor on "
            f"the median Lucas-Kanade residual of an image pair), got {value!r}"
        )
    return k


def _track_local_affine(cfg: Mapping[str, Any]) -> float | None:
    """Option ``track_local_affine``: ``None`` (off) or a positive radius in pixels."""
    value = cfg["track_local_affine"]
    if value is None:
        return None
    r = None if isinstance(value, bool) else _number_above(value, 0.0)
    if r is None:
        raise InputFormatError(
            "option 'track_local_affine': expected null (off) or a positive radius in pixels "
            f"(the neighbourhood whose flow gives each track's patch warp), got {value!r}"
        )
    if bool(cfg["track_affine"]):
        raise InputFormatError(
            "options 'track_affine' and 'track_local_affine' both refine the tracks' patch "
            "warp: set only one of them"
        )
    return r


def _loss_scale(cfg: Mapping[str, Any]) -> float:
    """Option ``epipolar_loss_scale``: a positive number of standard deviations."""
    k = _number_above(cfg["epipolar_loss_scale"], 0.0)
    if k is None:
        raise InputFormatError(
            "option 'epipolar_loss_scale': expected a positive number (standard deviations "
            f"of a pair's epipolar distances), got {cfg['epipolar_loss_scale']!r}"
        )
    return k


def _covariance_lag(cfg: Mapping[str, Any], steps: list[int]) -> int:
    """Option ``covariance_lag``: ``None`` (0), a whole number of steps >= 0, or ``"auto"``
    (the largest of ``steps``, the pair steps in use)."""
    value = cfg["covariance_lag"]
    if value is None:
        return 0
    if isinstance(value, str) and value == "auto":
        return max(steps)
    lag = _number_above(value, -1.0)
    if isinstance(value, bool) or lag is None or lag != int(lag):
        raise InputFormatError(
            "option 'covariance_lag': expected null or a whole number of frames >= 0 (null or "
            "0: image pairs clustered by their first frame only) or \"auto\" (the largest of "
            f"pair_steps), got {value!r}"
        )
    return int(lag)


@dataclass(frozen=True, eq=False)
class DiscreteSetup:
    """The fiducial motions of a run and the image pairs the method compares.

    Attributes:
        B0: (M, 4, 4) per-step fiducial (laser) motions ``T_lk_lk+1``, frames ``stride`` apart.
        B_odo: (M, 4, 4) the same steps from odometry (``B0`` when there is none).
        frames: (M + 1,) image index of each step's start (and the last end).
        steps: how many steps apart the compared images are (``pair_steps``).
        spans: ``(first step, stop step)`` of every image pair.
        notes: where the motions came from (diagnostics).
        he_cfg: the hand-eye options shared with the ``handeye`` method.
    """

    B0: Any
    B_odo: Any
    frames: list[int]
    steps: list[int]
    spans: list[tuple[int, int]]
    notes: dict[str, Any]
    he_cfg: dict[str, Any]


def discrete_setup(obs: MotionLrfObservations, cfg: Mapping[str, Any]) -> DiscreteSetup:
    """Fiducial motions and image-pair spans of ``obs`` under the (full) config ``cfg``."""
    scheme = handeye._check_choice(cfg, "scheme", ("joint", "alternate"))
    stride = int(cfg["stride"])
    he_cfg = {**handeye.DEFAULTS, **{k: cfg[k] for k in (
        "laser_motion_source", "scan_matcher", "k_fraction", "stride", "camera_height",
        "camera_height_sigma", "prior_xyz_rpy", "prior_sigma")}}
    B_all, notes = handeye.collect_laser_motions(obs, he_cfg)
    odo = obs.odometry_motions()
    B_odo_all = B_all if odo is None else handeye._stride_motions(odo, stride)
    # Per-step motions chain frames 0, stride, 2 stride, ...: the motions over ``stride``
    # frames start at every frame, keep every stride-th.
    B0, B_odo = B_all[::stride], B_odo_all[::stride]
    frames = [j * stride for j in range(B0.shape[0] + 1)]
    steps = [1] if scheme == "alternate" else _pair_steps(cfg["pair_steps"])
    spans = [(j, j + s) for s in steps for j in range(B0.shape[0] - s + 1)]
    if not spans:
        raise InsufficientDataError(
            f"motion-discrete: {len(frames)} frames give no image pairs {steps} frames apart"
        )
    return DiscreteSetup(B0, B_odo, frames, steps, spans, dict(notes), he_cfg)


def track_pairs(
    obs: MotionLrfObservations, cfg: Mapping[str, Any], setup: DiscreteSetup, X: Any, B: Any,
) -> tuple[list[Any], list[str]]:
    """Correspondences of every span's images: ``(EpipolarPair list, skipped reasons)``.

    With ``predict_rotation`` the second image is warped by the camera rotation that
    ``X`` (4, 4) ``T_cam0_lrf`` and the motions ``B`` predict before tracking.
    """
    from camlidar.optim.handeye_epipolar import EpipolarPair
    from camlidar.optim.handeye_visual_odometry import image_correspondences

    spans, frames = setup.spans, setup.frames
    rotations = None
    if bool(cfg["predict_rotation"]):
        rotations = [(X @ se3.compose(*B[a:b]) @ se3.inverse(X))[:3, :3] for a, b in spans]
    corr, reasons = image_correspondences(
        obs.images, obs.camera, pairs=[(frames[a], frames[b]) for a, b in spans],
        rotations=rotations, window=int(cfg["track_window"]),
        max_fb_px=float(cfg["track_fb_px"]), max_corners=int(cfg["max_corners"]),
        quality=float(cfg["corner_quality"]), min_distance=float(cfg["corner_distance"]),
        max_residual=_track_max_residual(cfg), affine=bool(cfg["track_affine"]),
        local_affine_px=_track_local_affine(cfg))
    pairs = [EpipolarPair(c[0], c[1], sp) for c, sp in zip(corr, spans, strict=True)
             if c is not None]
    return pairs, reasons


def epipolar_objective(
    obs: MotionLrfObservations, config: Mapping[str, Any], X: Any,
) -> tuple[Any, int]:
    """``(score, n_pairs)``: ``score(T_cam0_lrf (4, 4))`` is the mean symmetric epipolar
    distance (pixels, eq. 15) with the images tracked at ``X`` and the fiducial motions held
    at their measured values (the joint scheme refines them; this is the cost before)."""
    from camlidar.optim.handeye_epipolar import mean_epipolar_distance

    cfg = {**DEFAULTS, **config}
    if not obs.images or obs.camera is None:
        raise InsufficientDataError("motion-discrete needs the camera images and camera model")
    setup = discrete_setup(obs, cfg)
    pairs, _ = track_pairs(obs, cfg, setup, X, setup.B0)
    focal = float(obs.camera.K[0, 0])
    return (lambda T: mean_epipolar_distance(T, setup.B0, pairs, focal)), len(pairs)


def calibrate_motion_discrete(
    observations: Any, config: Mapping[str, Any], initial: CalibrationResult | None
) -> CalibrationResult:
    """Registered entry point: see the module docstring."""
    from camlidar.optim.handeye_epipolar import EpipolarPair, iterate_discrete
    from camlidar.optim.handeye_refine import single_axis_test

    if not isinstance(observations, MotionLrfObservations):
        raise InputFormatError("motion-discrete calibrates motion-lrf data")
    obs = observations
    cfg = {**DEFAULTS, **config}
    if not obs.images or obs.camera is None:
        raise InsufficientDataError("motion-discrete needs the camera images and camera model")
    scheme = handeye._check_choice(cfg, "scheme", ("joint", "alternate"))
    fid_sigma, fid_floor = _fiducial_sigmas(cfg)
    _track_max_residual(cfg)  # checked before any tracking
    _track_local_affine(cfg)
    loss = handeye._check_choice(cfg, "epipolar_loss", ("huber", "cauchy"))
    loss_scale = _loss_scale(cfg)
    setup = discrete_setup(obs, cfg)
    he_cfg, notes, B0, B_odo = setup.he_cfg, setup.notes, setup.B0, setup.B_odo
    frames, steps, spans = setup.frames, setup.steps, setup.spans
    cov_kind = handeye._check_choice(cfg, "covariance", ("sandwich", "jackknife", "model"))
    cov_lag = _covariance_lag(cfg, steps)

    # Starting extrinsic.
    if initial is not None:
        X0 = initial.get(obs.camera_frame, obs.lrf_frame).T
        start = "initial guess"
    elif cfg["prior_xyz_rpy"] is not None:
        X0 = se3.transform_from_xyz_rpy(np.asarray(cfg["prior_xyz_rpy"], dtype=float))
        start = "prior_xyz_rpy"
    else:
        he = handeye.calibrate_handeye(obs, {**he_cfg, "camera_motion_source": "auto"}, None)
        X0 = he.primary.T
        start = f"handeye ({he.diagnostics['camera_motion_source']} camera motions)"

    def correspondences(X: Any, B: Any) -> tuple[list[Any], list[str]]:
        return track_pairs(obs, cfg, setup, X, B)

    pairs, reasons = correspondences(X0, B0)
    n_single = sum(1 for a, b in spans if b - a == 1)
    ok_single = sum(1 for p in pairs if p.span is not None and p.span[1] - p.span[0] == 1)
    if ok_single < max(2, n_single // 2):
        first = reasons[0] if reasons else "no image pairs"
        raise InsufficientDataError(
            f"motion-discrete: {n_single - ok_single} of {n_single} consecutive image pairs "
            f"have no usable correspondences; first: {first}"
        )

    beta = np.array([se3.so3_log(B[:3, :3]) for B in B0]).reshape(-1, 3)
    planar = single_axis_test(beta, 1e-3)
    prior = handeye._prior(he_cfg)
    focal = float(obs.camera.K[0, 0])
    # In the alternate scheme the joint model only supplies the covariance at the
    # alternation's solution (no re-solve), so the fiducial noise is reported, not estimated.
    fid_kw: dict[str, Any] = {
        "estimate_fiducial_sigma": bool(cfg["estimate_fiducial_sigma"]),
        "estimate_image_scale": bool(cfg["estimate_image_scale"]),
        "fiducial_sigma_floor": fid_floor,
    }
    from camlidar.optim.handeye_epipolar import joint_discrete, mean_epipolar_distance

    if scheme == "alternate":
        # The seed's scheme (§4.1.2): X by eq. 15, then each fiducial motion by eq. 17.
        keep = [p.span[0] for p in pairs if p.span is not None]
        single = [EpipolarPair(p.x0, p.x1) for p in pairs]
        scans = None
        if obs.scans and planar and float(cfg["alpha"]) > 0:
            scans = [(obs.scans[frames[j]].points(), obs.scans[frames[j + 1]].points())
                     for j in keep]
        sol, B_keep, history = iterate_discrete(
            single, B0[keep], B_odo[keep], X0, focal,
            scans=scans, alpha=float(cfg["alpha"]), prior=prior,
            max_iterations=int(cfg["max_iterations"]),
            refine_motions=bool(cfg["refine_motions"]), planar=planar,
            odometry_sigma=(float(cfg["odometry_sigma_m"]),
                            np.radians(float(cfg["odometry_sigma_deg"]))),
        )
        B = B0.copy()
        B[keep] = B_keep
        # The alternation's own covariance treats the fiducial motions as exact, which is
        # far too confident; take the joint model's (motions marginalised) at its solution.
        cov_sol, _ = joint_discrete(
            pairs, B, sol.T_cam0_lrf, focal, planar=planar, sigma_px=float(cfg["sigma_px"]),
            fiducial_sigma=fid_sigma, prior=prior, max_evaluations=0,
            estimate_sigma=bool(cfg["estimate_sigma"]),
            covariance=cov_kind,
            covariance_lag=cov_lag,
        )
        sol = cov_sol
    else:
        before = mean_epipolar_distance(X0, B0, pairs, focal)
        kw: dict[str, Any] = {
            "planar": planar, "sigma_px": float(cfg["sigma_px"]), "fiducial_sigma": fid_sigma,
            "prior": prior, "estimate_sigma": bool(cfg["estimate_sigma"]), **fid_kw,
            "covariance": cov_kind,
            "covariance_lag": cov_lag, "loss": loss, "huber": loss_scale,
        }
        sol, B = joint_discrete(pairs, B0, X0, focal, **kw)
        history = [{"iteration": 1, "mean_epipolar_px_before": before,
                    "mean_epipolar_px_after": sol.mean_distance_px,
                    "n_pairs": len(pairs), "evaluations": sol.iterations}]
        if bool(cfg["retrack"]):
            pairs, reasons = correspondences(sol.T_cam0_lrf, B)
            # Start again from X0 and the measured motions: the new correspondences are a
            # new measurement, and the first solution would bias the second.
            sol, B = joint_discrete(pairs, B0, X0, focal, **kw)
            history.append({"iteration": 2,
                            "mean_epipolar_px_before": mean_epipolar_distance(X0, B0, pairs,
                                                                              focal),
                            "mean_epipolar_px_after": sol.mean_distance_px,
                            "n_pairs": len(pairs), "evaluations": sol.iterations})
    diag: dict[str, Any] = dict(notes)
    diag.update({
        "start": start,
        "n_pairs": len(pairs),
        "pair_steps": steps,
        "planar_fiducial_motion": bool(planar),
        "scheme": scheme,
        "covariance": cov_kind,
        "covariance_lag": cov_lag,
        "hausdorff_term": scheme == "alternate" and obs.scans != () and planar
        and float(cfg["alpha"]) > 0,
        "mean_epipolar_px_initial": history[0]["mean_epipolar_px_before"],
        "mean_epipolar_px_final": sol.mean_distance_px,
        "iterations": len(history),
        "fiducial_correction_mean_mm": float(1000 * np.mean(
            [np.linalg.norm(se3.se3_log(b @ se3.inverse(b0))[:3]) for b, b0 in zip(B, B0,
                                                                                 strict=True)])),
        "history": history,
        "unobservable": [d.as_dict() for d in sol.unobservable],
        "weak": [d.as_dict() for d in sol.weak],
    })
    if sol.sigma_px:
        diag["epipolar_sigma_px_median"] = float(np.median(sol.sigma_px))
    if sol.fiducial_sigma:
        diag["fiducial_sigma_estimated"] = bool(cfg["estimate_fiducial_sigma"]) and (
            scheme == "joint")
        diag["fiducial_sigma_used_m"] = float(sol.fiducial_sigma[0])
        diag["fiducial_sigma_used_deg"] = float(np.degrees(sol.fiducial_sigma[1]))
        if sol.fiducial_redundancy:
            diag["fiducial_redundancy"] = [float(v) for v in sol.fiducial_redundancy]
    if scheme == "joint":
        diag["image_variance_factor"] = float(sol.image_variance_factor)
        if np.isfinite(sol.image_redundancy):
            diag["image_redundancy"] = float(sol.image_redundancy)
    if reasons:
        diag["skipped_image_pairs"] = reasons
    if sol.unobservable:
        diag["note"] = (
            "the motions do not determine: " + "; ".join(d.name for d in sol.unobservable)
            + ". Its value is held at the start (variance inflated); give camera_height or a "
            "prior (prior_xyz_rpy, prior_sigma) to fix it."
        )
    ext = Extrinsic(sol.T_cam0_lrf, obs.camera_frame, obs.lrf_frame, sol.covariance)
    return CalibrationResult("motion-discrete", (ext,), diag, dict(config))


register(
    Method(
        name="motion-discrete",
        summary="camera-LRF extrinsic by epipolar geometry of the robot's motion (seed 000 §4.1)",
        observation_kinds=("motion-lrf",),
        calibrate=calibrate_motion_discrete,
        defaults=DEFAULTS,
        scenario="motion-lrf",
        demo_config={"max_iterations": 2},
        ranges=RANGES,
    )
)
