"""Method ``motion-differential``: camera ↔ LRF extrinsic from optic flow on the laser plane.

Seed 000, §4.2. The laser points of each scan, mapped by the current ``T_cam0_lrf`` into the
image, must move with the optic flow that the camera motion induces on the laser plane
(:mod:`camlidar.costs.flow_laser_plane`); the optic-flow constraint ``Ix u + Iy v + It``
at those points is minimised by Levenberg–Marquardt-type least squares (scipy's
trust-region solver, robust loss) over the left perturbation of ``T_cam0_lrf``.

Fiducial motion (option ``motion``):

* ``known`` (``auto`` picks it when the data carries laser motions or odometry): the LRF
  twist of each frame pair is given (``given`` laser motions, else ``odometry``);
* ``joint``: the LRF twist of every pair is estimated with the extrinsic, started from the
  given laser motions or odometry with a Gaussian prior about them (``twist_prior_deg``,
  ``twist_prior_m``; 0 for none), or from rest when the data has neither;
* ``eight``: the seed's formulation without fiducial motion: the eight flow parameters of
  each pair are eliminated by linear least squares (eq. 24).

The residual is the warped brightness constancy (``warp``, default; eq. 22 linearised about
the predicted displacement, valid for image motion of many pixels) or eq. 22 itself at
mid-time (``warp=False``, small motion only); see :mod:`camlidar.costs.flow_laser_plane`.
Frame pairs are consecutive images, or ``(k, k + g)`` for each gap ``g`` in ``gaps``.

The cost is local, so the solver runs in two stages. First a global stage over the rotation
only (``global_sigmas``, default 10 and 6 pixels; ``[]`` switches it off): Nelder–Mead on
the method's robust score (:func:`flow_score`'s cost) of images smoothed that strongly,
with a simplex of ``global_step_deg`` (scaled with the smoothing), every
``global_subsample``-th laser point, and the guess's translation held. Several degrees off,
the linearised residuals of Levenberg–Marquardt disagree from point to point and its step
is short and badly aimed, while the smoothed cost still falls steadily towards the truth.
The stage starts from the guess and from its rotations by each angle of ``multistart_deg``
(default 10 deg) about ±x, ±y, ±z of the camera; of the minima found at the first scale,
those that keep fewer than ``multistart_min_view`` of the laser points in view are dropped
(with the scan turned out of the image the score is the flat penalty of invalid points,
which at 10 px can undercut the true rotation's: in the bare room 30-60 deg off), minima
within ``multistart_merge_deg`` of a better one are merged, and the ``multistart_keep``
(default 1) lowest go on through the other scales and each through Levenberg–Marquardt,
the lowest final objective kept. Then Levenberg–Marquardt-type least squares
(scipy's trust-region solver) runs coarse to fine over the smoothing scales ``sigmas``
(pixels, default 3 and 1.5) on all points and all six parameters (with the global stage off,
``multistart_deg`` applies to the coarsest of these instead, ranked by the flow score).
At 1 px the cost is rough: the minimum next to the truth can have a basin only a few tenths
of a degree wide with minima of higher or lower cost beside it (in the benchmark's complex
room with little texture four minima 1-3 deg apart within 0.06 of each other in mean robust
cost per laser point), and which one the fit reaches depends on where the coarser scales
left it: ``sigmas=[3, 1]``, the earlier default, missed the minimum next to the truth from
a 15 deg start in the complex room with good texture, and ``[3, 2, 1]`` fixed that but
spread the fits of the room with little texture over those minima. At 1.5 px every fit of
the benchmark's complex rooms from up to 20 deg ends within 0.19 deg / 15 mm of the minimum
reached from the truth, but one that ends 6 deg off at a lower cost than it, and that
minimum is nearer the truth than the 1 px one (0.99 against 1.06 deg, 1.68 against 2.18 deg;
in the simple room with good texture 0.68 against 0.56 deg, 22 against 27 mm). The
Cramér–Rao bound of the residual at 3 px is no worse than at 1 px (image noise averaged over
neighbouring pixels; computed at those two), so 1.5 px is not expected to lose precision.
The texture test runs at the finest scale too, where smoothing lowers faint gradients: in
the simple room with little texture, whose data fix the rotation only to about 1.5 deg, it
now refuses from the truth (23 of 524 laser points above ``min_gradient``, 33 at 1 px).
With three or more ``sigmas`` the finest fit starts from the result of every coarser scale
(``finest_from_every_scale``, default on; off: from the last only) and keeps the lowest
objective; ``finest_restarts_deg`` adds starts turned by each angle about +-x, +-y, +-z from
the last coarser result (default none).
Basins and times per scene are in docs/motion.md (benches/motion_differential.py).
The robust loss (``loss``, ``f_scale``) is applied by transforming the rows
(``sign(r) sqrt(rho)``) so that a Gaussian prior on the translation (``translation_prior_m``
about the initial guess, default 5 cm; 0 for none) stays quadratic: the flow
constrains the lever arm weakly (it enters through ``t x w`` and through small image shifts
along the scene), and without a prior the solver can wander along it.

The initial guess comes from ``initial`` (``--init``), else ``initial_xyz_rpy``, else the
closed-form hand-eye solution of the data's camera and laser motions. With
``rotation_start="auto"`` or ``"handeye"`` its rotation is replaced by the closed-form
hand-eye rotation (eq. 8–9) of the camera rotations estimated from the images (essential
matrix) and the laser motions, the guess's translation kept: it does not depend on the
guess's rotation at all. ``auto`` keeps the guess's rotation, with the reason in the
diagnostics (``rotation_start``), when the images or motions do not give one (too little
texture, rotation about one axis); ``handeye`` raises instead; camera rotations that
disagree with the hand-eye rotation by more than ``rotation_start_max_residual_deg``
(median) count as not giving one. The default ``guess`` keeps the guess: on the simulated
rooms the image rotations are a few degrees off (7 deg in the complex room with good
texture), which the global stage then has to undo, so the hand-eye rotation pays only for
guesses further off than that stage reaches (benches/motion_differential.py).

Result: ``T_cam0_lrf`` (parent camera frame, child LRF frame) with a covariance from the
Gauss–Newton information at the finest scale (prior included), scaled by the residual
variance. Neighbouring laser points share smoothed pixels, so residuals are correlated and
this covariance is a lower bound (diagnostic ``covariance_note``). The eigenvalue ratios of
the flow data's own information (``information_eigenvalue_ratios``, metres and radians)
below ``weak_ratio`` are reported as weak directions with a ``note``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from camlidar.costs.flow_laser_plane import (
    DerivativeSampler,
    FlowPair,
    ImageDerivatives,
    residuals_eight_parameter,
    residuals_known_motion,
    residuals_warped,
)
from camlidar.data.extrinsic import Extrinsic
from camlidar.data.motion_lrf import MotionLrfObservations
from camlidar.data.result import CalibrationResult
from camlidar.errors import (
    CalibrationError,
    DegenerateConfigurationError,
    InputFormatError,
    InsufficientDataError,
    NotConvergedError,
)
from camlidar.geometry import se3
from camlidar.methods.registry import Method, register

__all__ = [
    "DEFAULTS",
    "DifferentialProblem",
    "build_problem",
    "calibrate_differential",
    "flow_score",
    "handeye_rotation_start",
    "solve_differential",
]

Array = NDArray[np.float64]

DEFAULTS: dict[str, Any] = {
    "motion": "auto",
    "warp": True,
    "sigmas": [3.0, 1.5],
    "finest_from_every_scale": True,
    "finest_restarts_deg": [],
    "global_sigmas": [10.0, 6.0],
    "global_step_deg": 6.0,
    "global_subsample": 2,
    "global_max_evals": 200,
    "multistart_deg": [10.0],
    "multistart_keep": 1,
    "multistart_min_view": 0.5,
    "multistart_merge_deg": 1.0,
    "loss": "soft_l1",
    "f_scale": 0.05,
    "gradient_eps": 0.05,
    "min_points": 50,
    "min_gradient": 0.003,
    "min_textured_points": 30,
    "max_pairs": 24,
    "gaps": [1],
    "max_nfev": 100,
    "initial_xyz_rpy": None,
    "rotation_start": "guess",
    "rotation_start_max_residual_deg": 1.0,
    "weak_ratio": 1e-3,
    "translation_prior_m": 0.05,
    "twist_prior_deg": 0.1,
    "twist_prior_m": 0.005,
}
# The numeric options' ranges (registry.Method.ranges, checked by resolve_config).
RANGES: dict[str, str] = {
    # a simplex step (rotation) of more than half a turn means nothing
    "global_step_deg": "(0, 180]",
    "global_subsample": "[1, inf)",
    # below 20 counts as 20
    "global_max_evals": "[1, inf)",
    "multistart_keep": "[1, inf)",
    # share of the best-seeing candidate's laser points in view; 0 drops none
    "multistart_min_view": "[0, 1]",
    # 0 merges none, 180 all
    "multistart_merge_deg": "[0, 180]",
    # scipy's least_squares f_scale
    "f_scale": "(0, inf)",
    # regulariser of the normal flow's division by the gradient: 0 divides by zero on flat
    # patches
    "gradient_eps": "(0, inf)",
    # minimum counts and gradient: 0 switches the check off
    "min_points": "[0, inf)",
    "min_gradient": "[0, inf)",
    "min_textured_points": "[0, inf)",
    # 0: every pair
    "max_pairs": "[0, inf)",
    # scipy's least_squares max_nfev
    "max_nfev": "[1, inf)",
    # a median rotation disagreement; 180 accepts any
    "rotation_start_max_residual_deg": "(0, 180]",
    # a ratio to the largest eigenvalue of the information; 0 reports none
    "weak_ratio": "[0, 1]",
    # 0: no prior
    "translation_prior_m": "[0, inf)",
    "twist_prior_deg": "[0, inf)",
    "twist_prior_m": "[0, inf)",
}

_MOTIONS = ("auto", "given", "odometry", "joint", "eight")


@dataclass(frozen=True, eq=False)
class DifferentialProblem:
    """Frame pairs ready for the solver.

    Attributes:
        camera: camera model of the images.
        P_lrf: (N_k, 3) laser points of the scan taken with the first image of pair k,
            LRF frame, one array per pair.
        xi_lrf: (M, 6) LRF twists per pair (known, or starting values for ``joint``), or
            ``None``.
        mode: ``known``, ``joint`` or ``eight``.
        derivatives: ``(k, sigma) -> DerivativeSampler`` of pair k at smoothing ``sigma``
            (pixels); :meth:`from_images` builds it from image pairs.
    """

    camera: Any
    P_lrf: list[Array]
    xi_lrf: Array | None
    mode: str
    derivatives: Callable[[int, float], DerivativeSampler]

    @classmethod
    def from_images(cls, camera: Any, images: list[tuple[Array, Array]], P_lrf: list[Array],
                    xi_lrf: Array | None, mode: str) -> DifferentialProblem:
        """Pairs of (H, W) grey images (0..1) with OpenCV derivatives (Gaussian + Scharr)."""
        def factory(k: int, sigma: float) -> DerivativeSampler:
            return ImageDerivatives.from_images(images[k][0], images[k][1], sigma)

        return cls(camera, P_lrf, xi_lrf, mode, factory)

    @property
    def n_pairs(self) -> int:
        """Number of frame pairs."""
        return len(self.P_lrf)

    def pairs(self, sigma: float) -> list[FlowPair]:
        """Frame pairs with derivatives at smoothing ``sigma`` (pixels)."""
        return [
            FlowPair(P, self.derivatives(k, sigma), None if self.xi_lrf is None else self.xi_lrf[k])
            for k, P in enumerate(self.P_lrf)
        ]


def _pair_residual(problem: DifferentialProblem, p: FlowPair, T: Array, xi: Array | None,
                   eps: float, warped: bool) -> tuple[Array, NDArray[np.bool_]]:
    if problem.mode == "eight":
        r, ok, _ = residuals_eight_parameter(T, p.P_lrf, problem.camera, p.derivatives, eps)
        return r, ok
    assert xi is not None
    if warped and isinstance(p.derivatives, ImageDerivatives):
        return residuals_warped(T, xi, p.P_lrf, problem.camera, p.derivatives, eps)
    return residuals_known_motion(T, xi, p.P_lrf, problem.camera, p.derivatives, eps)


def _twist(problem: DifferentialProblem, p: FlowPair, theta: Array, k: int) -> Array | None:
    return theta[6 + 6 * k:12 + 6 * k] if problem.mode == "joint" else p.xi_lrf


@dataclass(frozen=True)
class _Prior:
    """Gaussian prior on the translation of ``T_cam0_lrf``: ``t_cam0_lrf`` (3,) and std (m).

    Its rows are whitened (``(t - t_prior) / sigma``) and not robustified; the flow rows are
    whitened by ``f_scale`` (see :func:`_robust_rows`), so one std of the prior weighs like
    one flow residual of ``f_scale`` pixels.
    """

    t: Array | None
    sigma: float
    twists: Array | None = None
    twist_sigma: Array | None = None

    def rows(self, T: Array, tail: Array) -> Array:
        out = [] if self.t is None else [(T[:3, 3] - self.t) / self.sigma]
        if self.twists is not None and self.twist_sigma is not None:
            out.append(((tail.reshape(-1, 6) - self.twists) / self.twist_sigma).reshape(-1))
        return np.concatenate(out) if out else np.zeros(0)

    @property
    def n_translation_rows(self) -> int:
        return 0 if self.t is None else 3


def _robust_rows(r: Array, loss: str, f: float) -> Array:
    """``sign(r) sqrt(rho((r / f)^2))``: plain least squares on these rows minimises the robust
    cost ``sum rho``, while prior rows appended to them stay quadratic."""
    return np.sign(r) * np.sqrt(_robust(r, loss, f))


def _unrobust(rows: Array, loss: str, f: float) -> Array:
    """Inverse of :func:`_robust_rows`: flow residuals in pixels."""
    z = rows * rows
    if loss == "linear":
        q = z
    elif loss == "huber":
        q = np.where(z <= 1, z, ((z + 1) / 2) ** 2)
    elif loss == "cauchy":
        q = np.expm1(z)
    else:
        q = (z / 2 + 1) ** 2 - 1
    return np.asarray(np.sign(rows) * f * np.sqrt(q))


def _residual_fn(
    problem: DifferentialProblem, pairs: list[FlowPair], T0: Array, eps: float, warped: bool,
    loss: str, f: float, prior: _Prior | None = None,
) -> Callable[[Array], Array]:
    """``f(theta) -> rows`` over ``theta = (delta (6,), [twists (6M,)])``, ``T = Exp(delta) T0``.

    Flow rows are robustified and whitened by :func:`_robust_rows`; prior rows follow.
    """

    def fun(theta: Array) -> Array:
        T = se3.se3_exp(theta[:6]) @ T0
        out = [_robust_rows(
                   _pair_residual(problem, p, T, _twist(problem, p, theta, k), eps, warped)[0],
                   loss, f)
               for k, p in enumerate(pairs)]
        if prior is not None:
            out.append(prior.rows(T, theta[6:]))
        return np.concatenate(out) if out else np.zeros(0)

    return fun


def _valid_count(problem: DifferentialProblem, pairs: list[FlowPair], T: Array,
                 theta: Array, eps: float, warped: bool) -> int:
    return sum(
        int(_pair_residual(problem, p, T, _twist(problem, p, theta, k), eps, warped)[1].sum())
        for k, p in enumerate(pairs)
    )


def _robust(r: Array, loss: str, f: float) -> Array:
    z = (r / f) ** 2
    if loss == "linear":
        return z
    if loss == "huber":
        return np.where(z <= 1, z, 2 * np.sqrt(z) - 1)
    if loss == "cauchy":
        return np.log1p(z)
    return 2.0 * (np.sqrt(1.0 + z) - 1.0)


def _score(r: Array, n_valid: int, loss: str, f: float) -> float:
    """Mean robust cost per laser point; invalid points cost as much as a 3 f_scale error."""
    n = r.size
    penalty = float(_robust(np.array([3.0 * f]), loss, f)[0])
    return float((np.sum(_robust(r, loss, f)) + (n - n_valid) * penalty) / max(n, 1))


def _starts(T0: Array, angles_deg: list[float]) -> list[Array]:
    out = [T0]
    for a in angles_deg:
        for axis in range(3):
            for s in (-1.0, 1.0):
                w = np.zeros(3)
                w[axis] = s * np.radians(float(a))
                # Rotation only: the lever arm is the weakly observed part, keep it.
                out.append(se3.make_transform(se3.so3_exp(w) @ T0[:3, :3], T0[:3, 3]))
    return out


def _pose_eval_fn(problem: DifferentialProblem, pairs: list[FlowPair],
                  cfg: Mapping[str, Any]) -> Callable[[Array], tuple[float, int]]:
    """``evaluate(T_cam0_lrf (4, 4)) -> (score, n_valid)`` over ``pairs``, laser motions held.

    ``score`` is :func:`_score`; ``n_valid`` the number of laser points seen in both images.
    """
    eps, warp = float(cfg["gradient_eps"]), bool(cfg["warp"])
    f, loss = float(cfg["f_scale"]), str(cfg["loss"])

    def evaluate(T: Array) -> tuple[float, int]:
        rs, n_ok = [], 0
        for p in pairs:
            r, ok = _pair_residual(problem, p, T, p.xi_lrf, eps, warp)
            rs.append(r)
            n_ok += int(ok.sum())
        return _score(np.concatenate(rs) if rs else np.zeros(0), n_ok, loss, f), n_ok

    return evaluate


def _pose_score_fn(problem: DifferentialProblem, pairs: list[FlowPair],
                   cfg: Mapping[str, Any]) -> Callable[[Array], float]:
    """``score(T_cam0_lrf (4, 4))`` over ``pairs``, laser motions held (:func:`_score`)."""
    evaluate = _pose_eval_fn(problem, pairs, cfg)
    return lambda T: evaluate(T)[0]


def _rotation_score_fn(problem: DifferentialProblem, pairs: list[FlowPair], T0: Array,
                       cfg: Mapping[str, Any]) -> Callable[[Array], float]:
    """``score(w (3,))`` of ``T = (Exp(w) R0, t0)``: the global stage's cost.

    The rotation is perturbed on the left and the translation kept: the lever arm is the
    weakly observed part, and letting it follow a wrong rotation lets it absorb the flow
    error (``t x w`` in the camera twist) instead of the rotation being corrected. The
    twists are the measured ones (or, in ``eight`` mode, eliminated per pair).
    """
    pose_score = _pose_score_fn(problem, pairs, cfg)
    R0, t0 = T0[:3, :3], T0[:3, 3]
    return lambda w: pose_score(se3.make_transform(se3.so3_exp(w) @ R0, t0))


@dataclass(frozen=True)
class _Candidate:
    """A rotation found by the global stage: its pose, score and laser points seen."""

    T: Array
    score: float
    n_valid: int
    start: int


def _distinct_candidates(cands: list[_Candidate], min_view: float, merge_deg: float,
                         keep: int) -> list[_Candidate]:
    """The best ``keep`` candidates, lowest score first, one per rotation.

    A candidate that sees fewer than ``min_view`` times the laser points of the
    best-seeing one is dropped: with the scan turned out of the image the score is the
    flat penalty of invalid points, which at strong smoothing can undercut the true
    rotation's (the bare room did so 30-60 deg off). Candidates within ``merge_deg`` of a
    better one are the same minimum.
    """
    most = max(c.n_valid for c in cands)
    seen = [c for c in cands if c.n_valid >= min_view * most and c.n_valid > 0]
    out: list[_Candidate] = []
    for c in sorted(seen, key=lambda c: c.score):
        if all(np.degrees(se3.rotation_angle(c.T[:3, :3] @ o.T[:3, :3].T)) > merge_deg
               for o in out):
            out.append(c)
        if len(out) == keep:
            break
    return out


def _global_rotation_stage(problem: DifferentialProblem, T_init: Array,
                           cfg: Mapping[str, Any]) -> tuple[list[Array], dict[str, Any]]:
    """Rotation-only, derivative-free search on strongly smoothed images.

    Returns ``([T_cam0_lrf (4, 4), ...], diagnostics)``: the rotations that minimise the
    robust flow score at the ``global_sigmas`` scales in turn (translation of ``T_init``
    kept), lowest score first. The first scale starts from ``T_init`` and from its
    rotations by ``multistart_deg`` about the camera axes; of its minima, those that keep
    fewer than ``multistart_min_view`` times the laser points of the best-seeing one in
    view are dropped (a scan turned out of the image scores the flat penalty of invalid
    points, which at 10 px can undercut the true rotation's), those within
    ``multistart_merge_deg`` of a better one merged, and at most ``multistart_keep`` are
    followed through the other scales. The caller refines each and keeps the lowest
    objective.

    Raises:
        NotConvergedError: every start turned the laser points out of the images.

    Why not Levenberg–Marquardt here: several degrees off, the laser points' predicted image
    motion is many pixels wrong; the linearised brightness residuals then disagree from
    point to point, so the Gauss–Newton step is short and badly aimed, although the summed
    cost itself still falls steadily towards the truth when the images are smoothed enough
    (benches/motion_differential.py). Its gradient is not usable either: laser points
    crossing the image border change the score in small steps. Nelder–Mead with a simplex of
    several degrees steps over those and follows the smoothed cost; the restart with a
    fresh simplex at each scale catches simplices that collapsed early.
    """
    from scipy.optimize import minimize

    sigmas = [float(s) for s in cfg["global_sigmas"]]
    sub = int(cfg["global_subsample"])
    if sub < 1:
        raise InputFormatError("option 'global_subsample': must be an integer >= 1")
    step0 = np.radians(float(cfg["global_step_deg"]))
    if not step0 > 0:
        raise InputFormatError("option 'global_step_deg': must be > 0 degrees")
    if min(sigmas) <= 0:
        raise InputFormatError("option 'global_sigmas': smoothing scales must be > 0 pixels")
    keep = int(cfg["multistart_keep"])
    if keep < 1:
        raise InputFormatError("option 'multistart_keep': must be an integer >= 1")
    max_evals = max(20, int(cfg["global_max_evals"]))
    starts = _starts(T_init, list(cfg["multistart_deg"]))
    levels: list[dict[str, Any]] = []
    start_scores: list[float] = []
    cands = [_Candidate(T_s, np.inf, 0, i) for i, T_s in enumerate(starts)]
    for level, sigma in enumerate(sigmas):
        # Neighbouring laser points see the same smoothed pixels at these scales, so a subset
        # carries the same information at a fraction of the cost.
        pairs = [FlowPair(p.P_lrf[::sub], p.derivatives, p.xi_lrf)
                 for p in problem.pairs(sigma)]
        evaluate = _pose_eval_fn(problem, pairs, cfg)
        step = step0 * sigma / sigmas[0]
        found: list[_Candidate] = []
        for c in cands:
            score = _rotation_score_fn(problem, pairs, c.T, cfg)
            w, sc, n_eval = np.zeros(3), score(np.zeros(3)), 1
            for size in (step, 0.5 * step):
                simplex = np.vstack([w, w + size * np.eye(3)])
                sol = minimize(score, w, method="Nelder-Mead",
                               options={"initial_simplex": simplex, "maxfev": max_evals,
                                        "xatol": 0.02 * size, "fatol": 1e-6})
                n_eval += int(sol.nfev)
                if float(sol.fun) < sc:
                    w, sc = np.asarray(sol.x, dtype=np.float64), float(sol.fun)
            T_w = se3.make_transform(se3.so3_exp(w) @ c.T[:3, :3], c.T[:3, 3])
            found.append(_Candidate(T_w, sc, evaluate(T_w)[1], c.start))
            levels.append({"sigma": sigma, "start": c.start, "score": sc,
                           "n_valid_points": found[-1].n_valid, "evaluations": n_eval,
                           "rotation_change_deg": float(np.degrees(np.linalg.norm(w)))})
        if level == 0:
            start_scores = [c.score for c in found]
        # With a single start there is nothing to rank (and no candidate is dropped).
        cands = found if len(found) == 1 else _distinct_candidates(
            found, float(cfg["multistart_min_view"]), float(cfg["multistart_merge_deg"]),
            keep if level == 0 else len(found))
        if not cands:
            raise NotConvergedError(
                "motion-differential: every start of the global stage turned the laser "
                "points out of the images; check the initial guess"
            )
    return [c.T for c in cands], {
        "global_stage": levels, "start_scores": start_scores,
        "global_candidates": [c.start for c in cands],
        "global_candidate_rotation_change_deg": [float(np.degrees(
            se3.rotation_angle(c.T[:3, :3] @ T_init[:3, :3].T))) for c in cands]}


def _jac_sparsity(pairs: list[FlowPair], prior: _Prior | None) -> Any:
    from scipy.sparse import lil_matrix

    m = len(pairs)
    n = sum(p.P_lrf.shape[0] for p in pairs)
    n_t = 0 if prior is None else prior.n_translation_rows
    n_w = 0 if prior is None or prior.twists is None else 6 * m
    S = lil_matrix((n + n_t + n_w, 6 + 6 * m), dtype=int)
    row = 0
    for k, p in enumerate(pairs):
        nk = p.P_lrf.shape[0]
        S[row:row + nk, :6] = 1
        S[row:row + nk, 6 + 6 * k:12 + 6 * k] = 1
        row += nk
    if n_t:
        S[row:row + 3, :6] = 1
        row += 3
    for j in range(n_w):
        S[row + j, 6 + j] = 1
    return S


def _lsq(problem: DifferentialProblem, pairs: list[FlowPair], T0: Array, theta_tail: Array,
         cfg: Mapping[str, Any], max_nfev: int, prior: _Prior | None) -> tuple[Array, Array, Any]:
    """One robust least-squares run from ``T0``; returns ``(T, twist tail, scipy result)``."""
    from scipy.optimize import least_squares

    eps = float(cfg["gradient_eps"])
    fun = _residual_fn(problem, pairs, T0, eps, bool(cfg["warp"]), str(cfg["loss"]),
                       float(cfg["f_scale"]), prior)
    x0 = np.concatenate([np.zeros(6), theta_tail])
    kw: dict[str, Any] = {}
    if problem.mode == "joint":
        kw["jac_sparsity"] = _jac_sparsity(pairs, prior)
    sol = least_squares(
        fun, x0, method="trf", x_scale=1.0, max_nfev=max_nfev, xtol=1e-12, ftol=1e-12, gtol=1e-12,
        diff_step=1e-6, **kw,
    )
    T = se3.se3_exp(sol.x[:6]) @ T0
    return T, np.asarray(sol.x[6:]), sol


def _finest_scale(problem: DifferentialProblem, fine: list[FlowPair],
                  coarse: list[tuple[float | None, Array, Array]], cfg: Mapping[str, Any],
                  max_nfev: int, prior: _Prior | None) -> tuple[Array, Array, Any, dict[str, Any]]:
    """Levenberg–Marquardt at the finest scale; returns ``(T, twist tail, scipy result, diag)``.

    ``coarse`` holds ``(sigma, T_cam0_lrf (4, 4), twist tail)`` after each coarser scale, in
    order. The fit starts from the last of them, and with ``finest_from_every_scale`` also
    from each earlier one and, for each angle of ``finest_restarts_deg``, from the last one
    turned by it about +-x, +-y, +-z; the lowest objective wins. At 1 px the cost is rough:
    the minimum next to the truth can have a basin a few tenths of a degree wide, with minima
    of higher cost beside it, and which of them the fit reaches depends on where the coarser
    scales left it; the objective tells them apart (benches/motion_differential.py).
    """
    starts = coarse if bool(cfg["finest_from_every_scale"]) else coarse[-1:]
    turns = [float(a) for a in cfg["finest_restarts_deg"] or []]
    sigma_last, T_last, tail_last = coarse[-1]
    # (sigma of the coarse result, turn in degrees, start, twist tail)
    runs = [(s, 0.0, T_s, t_s) for s, T_s, t_s in reversed(starts)]
    runs += [(sigma_last, a, T_t, tail_last)
             for a in turns for T_t in _starts(T_last, [a])[1:]]
    best: tuple[Array, Array, Any] | None = None
    costs: list[float] = []
    won: tuple[float | None, float] = (None, 0.0)
    for sigma, turn, T_s, tail_s in runs:
        T, tail, sol = _lsq(problem, fine, T_s, tail_s, cfg, max_nfev, prior)
        costs.append(float(sol.cost))
        if best is None or float(sol.cost) < float(best[2].cost):
            best, won = (T, tail, sol), (sigma, turn)
    assert best is not None
    return (*best, {"finest_start_sigmas": [r[0] for r in runs],
                    "finest_start_turns_deg": [r[1] for r in runs],
                    "finest_costs": costs, "finest_start_sigma": won[0],
                    "finest_start_turn_deg": won[1]})


def solve_differential(
    problem: DifferentialProblem, T_init: Array, config: Mapping[str, Any]
) -> tuple[Array, Array, dict[str, Any]]:
    """Coarse-to-fine, multi-start minimisation: ``(T_cam0_lrf, covariance (6, 6), diag)``."""
    cfg = {**DEFAULTS, **config}
    sigmas = [float(s) for s in cfg["sigmas"]]
    if not sigmas or min(sigmas) <= 0:
        raise InputFormatError("option 'sigmas': need one or more positive smoothing scales")
    if any(not float(a) > 0 for a in cfg["finest_restarts_deg"] or []):
        raise InputFormatError("option 'finest_restarts_deg': angles must be > 0 degrees")
    loss, f = str(cfg["loss"]), float(cfg["f_scale"])
    if loss not in ("linear", "huber", "soft_l1", "cauchy"):
        raise InputFormatError(f"option 'loss': {loss!r} is not linear, huber, soft_l1, cauchy")
    eps = float(cfg["gradient_eps"])
    max_nfev = int(cfg["max_nfev"])
    m = problem.n_pairs
    tail0 = (np.zeros(6 * m) if problem.xi_lrf is None else problem.xi_lrf.reshape(-1)) \
        if problem.mode == "joint" else np.zeros(0)

    # The texture test runs on the finest scale, where it decides what the final fit sees.
    fine = problem.pairs(sigmas[-1])
    _check_texture(fine, problem, T_init, cfg)
    n_flow = sum(p.P_lrf.shape[0] for p in fine)
    t_prior, sig_t = None, 1.0
    # 0 (or null from the library) switches a prior off.
    if cfg["translation_prior_m"] is not None and float(cfg["translation_prior_m"]) != 0:
        sig_t = float(cfg["translation_prior_m"])
        if not sig_t > 0:
            raise InputFormatError("option 'translation_prior_m': must be > 0 metres (0: none)")
        # The flow constrains the lever arm only weakly (it enters through t x w and small
        # image shifts along the walls); the prior keeps LM from wandering along it.
        t_prior = np.array(T_init[:3, 3])
    tw, tw_sig = None, None
    if problem.mode == "joint" and problem.xi_lrf is not None \
            and cfg["twist_prior_deg"] is not None and cfg["twist_prior_m"] is not None \
            and float(cfg["twist_prior_deg"]) != 0 and float(cfg["twist_prior_m"]) != 0:
        # Measured fiducial motions (odometry, scan matching) with their noise: refine them
        # with the extrinsic rather than trusting them exactly (cf. seed 000, eq. 17).
        sr, sm = np.radians(float(cfg["twist_prior_deg"])), float(cfg["twist_prior_m"])
        if not (sr > 0 and sm > 0):
            raise InputFormatError("options 'twist_prior_deg'/'twist_prior_m': must be > 0")
        tw = np.array(problem.xi_lrf, dtype=np.float64)
        tw_sig = np.array([sm, sm, sm, sr, sr, sr])
    prior = None if (t_prior is None and tw is None) else _Prior(t_prior, sig_t, tw, tw_sig)

    T, tail = T_init, tail0
    scores: list[float] = []
    global_diag: dict[str, Any] = {}
    # The global stage needs twists to predict the flow: measured ones, or the eight-parameter
    # elimination; joint mode started from rest has neither.
    use_global = bool(list(cfg["global_sigmas"] or [])) and not (
        problem.mode == "joint" and problem.xi_lrf is None)
    global_starts: list[Array] = []
    if use_global:
        global_starts, global_diag = _global_rotation_stage(problem, T_init, cfg)
        scores = list(global_diag.pop("start_scores"))
    sol = None
    candidate_costs: list[float] = []
    finest_diag: dict[str, Any] = {}
    if use_global:
        # Each minimum the global stage kept is refined through every scale, and the lowest
        # objective at the finest (robust flow cost plus the priors, what LM minimises) wins:
        # the coarse scores of different minima are too close to rank them reliably.
        best: tuple[float, Array, Array, Any] | None = None
        for i_s, T_s in enumerate(global_starts):
            coarse: list[tuple[float | None, Array, Array]] = [(None, T_s, tail)]
            for sigma in sigmas[:-1]:
                T_c, tail_c, _ = _lsq(problem, problem.pairs(sigma), coarse[-1][1],
                                      coarse[-1][2], cfg, max_nfev, prior)
                coarse.append((sigma, T_c, tail_c))
            T_c, tail_c, sol_c, fin = _finest_scale(problem, fine, coarse[1:] or coarse, cfg,
                                                    max_nfev, prior)
            candidate_costs.append(float(sol_c.cost))
            if best is None or float(sol_c.cost) < best[0]:
                best = (float(sol_c.cost), T_c, tail_c, sol_c)
                finest_diag = fin
                global_diag["global_start_kept"] = global_diag["global_candidates"][i_s]
                global_diag["global_rotation_change_deg"] = float(np.degrees(
                    se3.rotation_angle(T_s[:3, :3] @ T_init[:3, :3].T)))
        assert best is not None
        _, T, tail, sol = best
    # Without the global stage the coarse levels run here (the first with the multistart);
    # the finest level follows from their results (all of them: see _finest_scale).
    n_coarse = len(sigmas) if len(sigmas) == 1 else len(sigmas) - 1
    coarse_lm: list[tuple[float | None, Array, Array]] = []
    for level, sigma in enumerate([] if use_global else sigmas[:n_coarse]):
        pairs = fine if level == len(sigmas) - 1 else problem.pairs(sigma)
        starts = _starts(T, list(cfg["multistart_deg"])) if level == 0 else [T]
        best = None
        for T_s in starts:
            Ts, tail_s, sol_s = _lsq(problem, pairs, T_s, tail, cfg,
                                     max_nfev if level else max(20, max_nfev // 3), prior)
            n_ok = _valid_count(problem, pairs, Ts, np.concatenate([np.zeros(6), tail_s]), eps,
                                bool(cfg["warp"]))
            sc = _score(_unrobust(sol_s.fun[:n_flow], loss, f), n_ok, loss, f)
            if level == 0:
                scores.append(sc)
            if best is None or sc < best[0]:
                best = (sc, Ts, tail_s, sol_s)
        assert best is not None
        _, T, tail, sol = best
        if level == 0 and len(starts) > 1:
            # Polish the chosen start at the coarse scale with the full iteration budget.
            T, tail, sol = _lsq(problem, pairs, T, tail, cfg, max_nfev, prior)
        coarse_lm.append((sigma, T, tail))
    if not use_global and len(sigmas) > 1:
        T, tail, sol, finest_diag = _finest_scale(problem, fine, coarse_lm, cfg, max_nfev, prior)
    assert sol is not None
    theta = np.concatenate([np.zeros(6), tail])
    n_valid = _valid_count(problem, fine, T, theta, eps, bool(cfg["warp"]))
    if n_valid < int(cfg["min_points"]):
        # A solution that sees (almost) no laser points has nothing left to fit: its cost is
        # the flat penalty of invalid points, not a calibration.
        raise NotConvergedError(
            f"motion-differential: only {n_valid} laser points fall inside the images at the "
            f"solution (need {cfg['min_points']}); the search left the scan plane's view, "
            "start closer to the truth"
        )
    cov, info_diag = _covariance(sol, n_valid, n_flow)
    # sol.x[:6] perturbs the start of the last run (T = Exp(x) T_start); the result's
    # covariance is of a left perturbation at T: Exp(x + d) ~= Exp(J_l(x) d) Exp(x).
    J_l = se3.se3_left_jacobian(sol.x[:6])
    cov = J_l @ cov @ J_l.T
    r = _unrobust(sol.fun[:n_flow], loss, f)
    diag: dict[str, Any] = {
        "mode": problem.mode,
        "n_pairs": m,
        "n_points": int(r.size),
        "n_valid_points": n_valid,
        "sigmas": sigmas,
        "n_starts": len(scores),
        "start_scores": [float(s) for s in scores],
        "candidate_costs": candidate_costs,
        **global_diag,
        **finest_diag,
        "cost": float(sol.cost),
        "score": _score(r, n_valid, loss, f),
        "rms_normal_flow_px": float(np.sqrt(np.sum(r * r) / max(n_valid, 1))),
        "median_abs_normal_flow_px": float(np.median(np.abs(r[r != 0])))
        if np.any(r != 0) else 0.0,
        "iterations": int(sol.nfev),
        "converged": bool(sol.status > 0),
        "solver_message": str(sol.message),
        **info_diag,
        "covariance_note": "Gauss-Newton information scaled by the residual variance; "
                           "smoothing correlates neighbouring residuals, so this is a lower "
                           "bound",
    }
    weak = [float(v) for v in diag["information_eigenvalue_ratios"]
            if v < float(cfg["weak_ratio"])]
    diag["n_weak_directions"] = len(weak)
    if weak:
        diag["note"] = (
            f"{len(weak)} direction(s) of the extrinsic are barely constrained (information "
            f"eigenvalue ratios {', '.join(f'{v:.1e}' for v in weak)} of the flow data, "
            "metres and radians): expect errors there well above the covariance; give the "
            "fiducial motion (motion=given/odometry), a translation prior "
            "(translation_prior_m), longer sequences, or a scene with more depth variation"
        )
    if problem.mode == "joint":
        diag["lrf_twists"] = [[float(v) for v in tail[6 * k:6 * k + 6]] for k in range(m)]
    return T, cov, diag


def _covariance(sol: Any, n_valid: int, n_flow: int) -> tuple[Array, dict[str, Any]]:
    """Posterior covariance of the extrinsic (prior rows included) and the observability of
    the flow data alone (eigenvalue ratios of its marginal information)."""
    J = sol.jac.toarray() if hasattr(sol.jac, "toarray") else np.asarray(sol.jac)
    p = J.shape[1]
    dof = max(n_valid - p, 1)
    s2 = float(np.sum(sol.fun[:n_flow] ** 2) / dof)
    Hd = J[:n_flow].T @ J[:n_flow]
    try:
        Hd_inv = np.linalg.pinv(Hd, rcond=1e-15, hermitian=True)
    except np.linalg.LinAlgError:
        Hd_inv = np.full((p, p), np.nan)
    Hm = np.linalg.pinv(Hd_inv[:6, :6], hermitian=True) if p > 6 else Hd
    ev = np.linalg.eigvalsh(0.5 * (Hm + Hm.T))
    ratios = ev / ev[-1] if ev[-1] > 0 else np.zeros(6)
    H = J.T @ J
    try:
        Hinv = np.linalg.pinv(H, rcond=1e-12, hermitian=True)
    except np.linalg.LinAlgError:
        Hinv = np.full((p, p), np.nan)
    cov = s2 * Hinv[:6, :6]
    cov = 0.5 * (cov + cov.T)
    if not np.all(np.isfinite(cov)) or np.min(np.linalg.eigvalsh(cov)) <= 0:
        cov = cov + np.eye(6) * max(1e-18, 1e-12 * float(np.trace(np.abs(cov))))
    return cov, {"information_eigenvalue_ratios": [float(v) for v in ratios],
                 "residual_variance": s2}


def _check_texture(pairs: list[FlowPair], problem: DifferentialProblem, T: Array,
                   cfg: Mapping[str, Any]) -> None:
    """Too few visible laser points -> InsufficientDataError; no texture -> Degenerate."""
    g_min = float(cfg["min_gradient"])
    n_vis = n_tex = 0
    for p in pairs:
        P = se3.transform_points(T, p.P_lrf)
        uv = problem.camera.project(P)
        D, ok = p.derivatives.sample(uv)
        n_vis += int(ok.sum())
        n_tex += int(np.sum(ok & (np.hypot(D[:, 0], D[:, 1]) > g_min)))
    if n_vis < int(cfg["min_points"]):
        raise InsufficientDataError(
            f"motion-differential: only {n_vis} laser points fall inside the images at the "
            f"initial guess (need {cfg['min_points']}); check the initial extrinsic and that "
            "the camera sees the scan plane"
        )
    if n_tex < int(cfg["min_textured_points"]):
        raise DegenerateConfigurationError(
            f"motion-differential: the images have no usable texture where the laser hits: "
            f"{n_tex} of {n_vis} visible laser points see an intensity gradient above "
            f"{g_min:g} per pixel (need {cfg['min_textured_points']}); the optic-flow "
            "constraint needs texture (lower min_gradient only if the images are dim)"
        )


def _initial(obs: MotionLrfObservations, config: Mapping[str, Any],
             initial: CalibrationResult | None) -> tuple[Array, str]:
    if initial is not None:
        return np.asarray(initial.get(obs.camera_frame, obs.lrf_frame).T), "initial guess"
    if config["initial_xyz_rpy"] is not None:
        v = np.asarray(config["initial_xyz_rpy"], dtype=np.float64)
        if v.shape != (6,) or not np.all(np.isfinite(v)):
            raise InputFormatError("option 'initial_xyz_rpy': expected 6 numbers (m, rad)")
        return se3.transform_from_xyz_rpy(v), "initial_xyz_rpy"
    if obs.camera_motions is not None and obs.laser_motions is not None:
        from camlidar.optim.handeye_linear import solve_handeye_linear

        try:
            lin = solve_handeye_linear(np.asarray(obs.camera_motions),
                                       np.asarray(obs.laser_motions))
        except CalibrationError as exc:
            raise InsufficientDataError(
                f"motion-differential needs an initial guess (--init or initial_xyz_rpy); "
                f"the closed-form hand-eye start failed: {exc}"
            ) from None
        return lin.T_cam0_lrf, "closed-form hand-eye of the given motions"
    raise InsufficientDataError(
        "motion-differential needs an initial guess: give --init FILE or "
        "initial_xyz_rpy=[x,y,z,roll,pitch,yaw], or data with camera and laser motions"
    )


def _fiducial_motions(obs: MotionLrfObservations, mode: str) -> Array | None:
    """The per-interval laser motions the fiducial ``motion`` mode uses, if any."""
    if mode == "eight":
        return None
    if mode in ("auto", "given", "joint") and obs.laser_motions is not None:
        return np.asarray(obs.laser_motions)
    return obs.odometry_motions()


def handeye_rotation_start(obs: MotionLrfObservations, config: Mapping[str, Any],
                    T0: Array) -> tuple[Array, str]:
    """``T0`` with its rotation from the closed-form hand-eye of image and laser rotations.

    Returns the start and a sentence saying where its rotation came from.

    Raises:
        CalibrationError (a subclass): ``rotation_start=handeye`` and no rotation could be
            estimated.
    """
    choice = str(config["rotation_start"])
    if choice not in ("auto", "handeye", "guess"):
        raise InputFormatError(
            f"option 'rotation_start': {choice!r} is not one of auto, handeye, guess"
        )
    if choice == "guess":
        return T0, "initial guess"
    from camlidar.optim.handeye_linear import solve_handeye_linear
    from camlidar.optim.handeye_visual_odometry import camera_motions_from_images

    try:
        B = _fiducial_motions(obs, str(config["motion"]))
        if B is None:
            raise InsufficientDataError(
                "no laser motions or odometry to pair with the camera rotations"
            )
        A, ok, reasons = camera_motions_from_images(list(obs.images), obs.camera, 1)
        n = min(A.shape[0], B.shape[0])
        ok = ok[:n]
        if int(ok.sum()) < 3:
            raise InsufficientDataError(
                f"only {int(ok.sum())} image pairs give a camera motion (need 3)"
                + (f"; first failure: {reasons[0]}" if reasons else "")
            )
        A_ok, B_ok = A[:n][ok], B[:n][ok]
        lin = solve_handeye_linear(A_ok, B_ok, metric_camera=False)
        R_X = lin.T_cam0_lrf[:3, :3]
        # Wrong camera rotations (faint texture, repeated patterns) still give a hand-eye
        # rotation; the rotations then disagree with it, which is checked here.
        res = np.degrees([se3.rotation_angle(a[:3, :3] @ (R_X @ b[:3, :3] @ R_X.T).T)
                          for a, b in zip(A_ok, B_ok, strict=True)])
        limit = float(config["rotation_start_max_residual_deg"])
        if float(np.median(res)) > limit:
            raise DegenerateConfigurationError(
                f"the camera rotations from the images disagree with the hand-eye rotation "
                f"by {float(np.median(res)):.2f} deg (median; limit {limit:g} deg): too "
                "little texture or wrong image motions"
            )
    except CalibrationError as exc:
        if choice == "handeye":
            raise type(exc)(f"motion-differential rotation_start=handeye: {exc}") from None
        return T0, f"initial guess (no hand-eye rotation: {exc})"
    T = np.array(T0, dtype=np.float64)
    T[:3, :3] = lin.T_cam0_lrf[:3, :3]
    return T, (f"closed-form hand-eye rotation of {int(ok.sum())} image/laser motion pairs, "
               "translation of the initial guess")


def build_problem(obs: MotionLrfObservations, config: Mapping[str, Any]) -> DifferentialProblem:
    """Frame pairs and fiducial motions from ``obs`` according to ``config['motion']``."""
    mode = str(config["motion"])
    if mode not in _MOTIONS:
        raise InputFormatError(f"option 'motion': {mode!r} is not one of {', '.join(_MOTIONS)}")
    if len(obs.images) < 2 or not obs.scans:
        raise InsufficientDataError(
            f"motion-differential needs image pairs with scans; the data has "
            f"{len(obs.images)} images and {len(obs.scans)} scans"
        )
    B: Array | None = None
    if mode in ("auto", "given", "joint") and obs.laser_motions is not None:
        B = np.asarray(obs.laser_motions)
    elif mode == "given":
        raise InsufficientDataError("motion=given but the data has no laser motions")
    if B is None and mode in ("auto", "odometry", "joint"):
        B = obs.odometry_motions()
        if B is None and mode == "odometry":
            raise InsufficientDataError("motion=odometry but the data has no odometry")
    if mode == "auto":
        if B is None:
            raise InsufficientDataError(
                "motion-differential: no laser motions or odometry; use motion=joint or "
                "motion=eight to estimate the motion from the images"
            )
        mode = "known"
    elif mode in ("given", "odometry"):
        mode = "known"
    gaps = sorted({int(g) for g in config["gaps"]})
    if not gaps or gaps[0] < 1:
        raise InputFormatError("option 'gaps': frame gaps must be integers >= 1, e.g. [1, 2]")
    n_int = len(obs.images) - 1
    if B is not None and B.shape[0] < n_int:
        raise InputFormatError(
            f"motion-differential: {B.shape[0]} laser motions for {n_int} image intervals"
        )
    # Pairs (k, k + g): longer gaps see more parallax, the warped residual copes with the
    # larger image motion.
    pairs = [(k, k + g) for g in gaps for k in range(len(obs.images) - g)]
    if not pairs:
        raise InsufficientDataError(
            f"motion-differential: no image pairs with gaps {gaps} in {len(obs.images)} images"
        )
    max_pairs = int(config["max_pairs"])
    if 0 < max_pairs < len(pairs):
        keep = np.unique(np.linspace(0, len(pairs) - 1, max_pairs).round().astype(int))
        pairs = [pairs[i] for i in keep]
    grey = {k: obs.images[k].grey().astype(np.float64) for kk in pairs for k in kk}
    images = [(grey[a], grey[b]) for a, b in pairs]
    P = [obs.scans[a].points() for a, _ in pairs]
    xi = None
    if B is not None and mode != "eight":
        xi = np.array([se3.se3_log(se3.compose(*B[a:b])) for a, b in pairs])
    return DifferentialProblem.from_images(obs.camera, images, P, xi, mode)


def flow_score(problem: DifferentialProblem, config: Mapping[str, Any]) -> Callable[[Array], float]:
    """``score(T_cam0_lrf (4, 4))``: the method's ``score`` at the finest smoothing scale.

    Mean robust optic-flow cost per laser point, invalid points charged as a 3 ``f_scale``
    error (:func:`_score`); the laser motions are held at their measured values, so in
    ``joint`` mode (where the method refines them) this is the cost before that refinement.

    Raises:
        InsufficientDataError: ``joint`` mode without measured laser motions to hold.
    """
    cfg = {**DEFAULTS, **config}
    pairs = problem.pairs(float(cfg["sigmas"][-1]))
    if problem.mode == "joint" and problem.xi_lrf is None:
        raise InsufficientDataError(
            "motion-differential (joint): no measured laser motions to hold while scoring"
        )
    return _pose_score_fn(problem, pairs, cfg)


def calibrate_differential(
    observations: Any, config: Mapping[str, Any], initial: CalibrationResult | None
) -> CalibrationResult:
    """Registered entry point: see the module docstring."""
    if not isinstance(observations, MotionLrfObservations):
        raise InputFormatError("motion-differential calibrates motion-lrf data")
    cfg = {**DEFAULTS, **config}
    obs = observations
    problem = build_problem(obs, cfg)
    T_guess, source = _initial(obs, cfg, initial)
    T0, rotation_source = handeye_rotation_start(obs, cfg, T_guess)
    T, cov, diag = solve_differential(problem, T0, cfg)
    if not (np.all(np.isfinite(T)) and np.all(np.isfinite(cov))):
        raise CalibrationError("motion-differential: the solution is not finite")
    diag["start"] = source
    diag["rotation_start"] = rotation_source
    diag["initial_xyz_rpy"] = [float(v) for v in se3.xyz_rpy_from_transform(T_guess)]
    diag["start_xyz_rpy"] = [float(v) for v in se3.xyz_rpy_from_transform(T0)]
    ext = Extrinsic(T, obs.camera_frame, obs.lrf_frame, cov)
    return CalibrationResult("motion-differential", (ext,), diag, dict(config))


register(
    Method(
        name="motion-differential",
        summary="camera-LRF extrinsic from optic flow on the laser plane (seed 000 §4.2)",
        observation_kinds=("motion-lrf",),
        calibrate=calibrate_differential,
        defaults=DEFAULTS,
        scenario="motion-lrf",
        demo_config={"max_pairs": 8},
        ranges=RANGES,
    )
)
