"""The discrete epipolar method of seed 000 (§4.1, eq. 13–17).

For a fiducial (LRF) motion ``B_j = T_lk_lk'`` and the extrinsic ``X = T_cam0_lrf`` the camera
moves by ``A_j = X B_j X^-1`` (eq. 6), which fixes the epipolar geometry of the image pair
(eq. 13: ``E_j = [t]x R`` with ``[R, t] = A_j^-1``). The residual of a correspondence
``(m, m')`` is the symmetric epipolar distance (eq. 15): the distance of ``m'`` to the epipolar
line ``E m`` and of ``m`` to ``E^T m'``, measured on the normalised image plane and multiplied
by the focal length, so in pixels.

The iterative scheme (§4.1.2):

1. fiducial motions from the LRF (scan matching, eq. 16) or odometry;
2. ``X`` minimising eq. 15 over all pairs with the fiducial motions fixed;
3. each fiducial motion re-estimated by eq. 17, ``rho(B) + alpha sigma(B)``: its pair's
   epipolar residual plus ``alpha`` times the ranked Hausdorff cost of its two scans (planar
   motion), plus a weak odometry prior that keeps the translation scale the images cannot see;
4. repeat 2–3 until ``X`` stops changing.

Unobservable directions of ``X`` are handled as in :mod:`camlidar.optim.handeye_refine`:
planar fiducial motions leave the camera height free; it is held at its initial value (or
fixed by a prior) and given a huge variance. The residuals here are whitened (pixels over
``sigma_px``, fiducial motions over their sigma), so the test is absolute: a direction whose
one-sigma exceeds ``unobservable_sigma`` (``weak_sigma``) units of 1 cm / 1 mrad is
unobservable (weak). Relative eigenvalue tests would flag the directions that only the
fiducial motions constrain, because the images pin the camera rotation far more tightly.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares, minimize

from camlidar.errors import (
    DegenerateConfigurationError,
    InputFormatError,
    InsufficientDataError,
)
from camlidar.geometry import se3
from camlidar.optim.handeye_refine import (
    Direction,
    HandEyePrior,
    camera_height_row,
    common_axis,
    eigen_covariance,
    observable_eigen,
    scaled_direction,
    single_axis_test,
)
from camlidar.optim.scanmatch_hausdorff import _Pair, planar_pose, planar_transform

__all__ = [
    "EpipolarPair",
    "EpipolarSolution",
    "cluster_influences",
    "estimate_extrinsic_epipolar",
    "iterate_discrete",
    "joint_discrete",
    "lag_window_meat",
    "mean_epipolar_distance",
    "refine_fiducial_motion",
    "symmetric_epipolar",
    "symmetric_epipolar_stack",
]

Array = NDArray[np.float64]

# Below this sum of redundancy numbers a group of fiducial rows has no residual to learn
# its noise from (variance-component estimation keeps the given sigma).
_MIN_REDUNDANCY = 0.1

# Parameter scales (metres, radians) that make the information matrix unit-free for the
# eigen-analysis: a centimetre and a milliradian weigh alike.
_S = np.array([0.01, 0.01, 0.01, 0.001, 0.001, 0.001])


@dataclass(frozen=True)
class EpipolarPair:
    """Correspondences of one image pair, normalised coordinates (undistorted).

    Attributes:
        x0: (N, 2) points in the image before the motion, ``(x/z, y/z)`` in the camera frame.
        x1: (N, 2) the same points in the image after it.
        span: ``(first, stop)``: the fiducial steps between the two images, so that the
            pair's fiducial motion is ``B_first @ ... @ B_(stop-1)``; ``None`` pairs the j-th
            correspondence set with the j-th fiducial motion alone. Spans let image pairs
            that are several steps apart (longer baselines, larger rotations) share the
            per-step fiducial motions, whose errors then correlate the pairs correctly.
    """

    x0: Array
    x1: Array
    span: tuple[int, int] | None = None


@dataclass(frozen=True)
class EpipolarSolution:
    """``X`` after the epipolar estimate (step 2)."""

    T_cam0_lrf: Array
    covariance: Array
    mean_distance_px: float
    unobservable: tuple[Direction, ...]
    weak: tuple[Direction, ...]
    iterations: int
    sigma_px: tuple[float, ...] = ()
    # Joint scheme: the fiducial noise per step (metres, radians) the covariance used, and
    # the redundancy (sum of redundancy numbers) of the translation and rotation rows.
    fiducial_sigma: tuple[float, ...] = ()
    fiducial_redundancy: tuple[float, ...] = ()
    # Joint scheme: the variance factor of the image pairs' camera motions (1: as the
    # point residuals say) and the redundancy of those motions it was estimated from.
    image_variance_factor: float = 1.0
    image_redundancy: float = float("nan")


def _camera_motion(X: Array, B: Array) -> Array:
    return X @ B @ se3.inverse(X)


def symmetric_epipolar(A_cam: Array, pair: EpipolarPair, focal: float) -> Array:
    """(2N,) signed symmetric epipolar distances (eq. 15) in pixels for motion ``A = T_c_c'``."""
    return symmetric_epipolar_stack(np.asarray(A_cam, dtype=np.float64)[None], pair, focal)[0]


def symmetric_epipolar_stack(A_cams: Array, pair: EpipolarPair, focal: float) -> Array:
    """(K, 2N) signed symmetric epipolar distances in pixels for K motions ``A_cams`` (K, 4, 4).

    One pass over the pair's points for all K motions (:func:`_epipolar_distances`): the
    numerical Jacobian's twelve perturbed motions cost about what one did, where a call per
    motion was mostly per-call overhead.
    """
    A = np.asarray(A_cams, dtype=np.float64)
    # inverse(A) = [R, t] maps points of the first camera into the second.
    R = np.swapaxes(A[:, :3, :3], 1, 2)
    t = -np.einsum("kij,kj->ki", R, A[:, :3, 3])
    # Only the direction of t matters; normalising it keeps a vanishing translation from
    # shrinking E (and with it every distance) towards a false minimum at t = 0.
    t = t / np.maximum(np.linalg.norm(t, axis=1), 1e-300)[:, None]
    t_hat = np.zeros((A.shape[0], 3, 3))
    t_hat[:, 0, 1], t_hat[:, 0, 2], t_hat[:, 1, 2] = -t[:, 2], t[:, 1], -t[:, 0]
    t_hat[:, 1, 0], t_hat[:, 2, 0], t_hat[:, 2, 1] = t[:, 2], -t[:, 1], t[:, 0]
    E = t_hat @ R
    out = np.empty((A.shape[0], 2 * pair.x0.shape[0]))
    _epipolar_distances(np.ascontiguousarray(E), np.ascontiguousarray(pair.x0, dtype=np.float64),
                        np.ascontiguousarray(pair.x1, dtype=np.float64), float(focal), out)
    return out


@numba.njit(cache=True, nogil=True)
def _epipolar_distances(E: Array, x0: Array, x1: Array, focal: float, out: Array) -> None:
    """``out[k]`` (2N,): the symmetric distances of every point pair under essential matrix
    ``E[k]`` (K, 3, 3), first ``(N,)`` to the lines in the second image, then in the first.

    One fused loop: the Levenberg-Marquardt steps evaluate 13 motions of every pair tens of
    times, where numpy's temporaries cost several times the arithmetic.
    """
    n = x0.shape[0]
    for k in range(E.shape[0]):
        e = E[k]
        for p in range(n):
            u0, v0, u1, v1 = x0[p, 0], x0[p, 1], x1[p, 0], x1[p, 1]
            # epipolar line of x0 in the second image (E x0) and of x1 in the first (E^T x1)
            a1 = e[0, 0] * u0 + e[0, 1] * v0 + e[0, 2]
            b1 = e[1, 0] * u0 + e[1, 1] * v0 + e[1, 2]
            c1 = e[2, 0] * u0 + e[2, 1] * v0 + e[2, 2]
            a0 = e[0, 0] * u1 + e[1, 0] * v1 + e[2, 0]
            b0 = e[0, 1] * u1 + e[1, 1] * v1 + e[2, 1]
            num = u1 * a1 + v1 * b1 + c1
            out[k, p] = focal * num / max(np.hypot(a1, b1), 1e-12)
            out[k, n + p] = focal * num / max(np.hypot(a0, b0), 1e-12)


def _span_motion(B: Array, pair: EpipolarPair, j: int) -> Array:
    """The fiducial motion of pair ``j``: ``B[j]``, or the product over its span."""
    if pair.span is None:
        return np.asarray(B[j], dtype=np.float64)
    return se3.compose(*B[int(pair.span[0]):int(pair.span[1])])


def mean_epipolar_distance(
    X: Array, B: Array, pairs: Sequence[EpipolarPair], focal: float
) -> float:
    """Mean absolute symmetric epipolar distance (pixels) for ``X`` and motions ``B``.

    ``B`` (M, 4, 4): one motion per pair, or per step for pairs with a span.
    """
    d = np.concatenate([np.abs(symmetric_epipolar(_camera_motion(X, _span_motion(B, p, j)),
                                                  p, focal))
                        for j, p in enumerate(pairs)])
    return float(np.mean(d)) if d.size else 0.0


def _prior_residuals(prior: HandEyePrior, X: Array) -> Array:
    """Whitened residuals of ``X = T_cam0_lrf`` (4, 4) against the prior (empty without one).

    One row per finite sigma of a full-pose prior (over xi of ``X T_prior^-1``) and one for
    a camera-height prior.
    """
    out = []
    if prior.T_cam0_lrf is not None and prior.sigma is not None:
        e = se3.se3_log(X @ se3.inverse(prior.T_cam0_lrf))
        out += [e[k] / prior.sigma[k] for k in range(6) if np.isfinite(prior.sigma[k])]
    if prior.camera_height is not None:
        h, _ = camera_height_row(X)
        out.append((h - prior.camera_height) / prior.camera_height_sigma)
    return np.asarray(out, dtype=np.float64)


def _null_directions(
    info: Array,
    X: Array,
    beta: Array,
    prior_res: Callable[[Array], Array],
    unobservable_sigma: float,
    single_axis: bool,
) -> tuple[Array, Array]:
    """Unobservable directions of ``X = T_cam0_lrf`` (4, 4), in scaled units.

    Args:
        info: (6, 6) scaled information matrix of ``X``.
        beta: (M, 3) rotation vectors of the fiducial motions.
        prior_res: the prior's residuals at a given ``X`` (empty without a prior).
        unobservable_sigma: one-sigma (1 cm / 1 mrad units) above which a direction is free.
        single_axis: treat the motions as rotating about one axis without testing ``beta``.

    Returns:
        ``(N (6, k) orthonormal basis of the free directions, eig_null (6, m) the
        near-null eigenvectors of info)``. With single-axis motions the translation along
        that axis (camera frame) is free unless the prior alone constrains it.
    """
    lam, V = np.linalg.eigh(info)
    eig_null = V[:, lam < unobservable_sigma**-2]
    cols = [eig_null]
    if single_axis or single_axis_test(beta, 1e-3):
        v = np.concatenate([X[:3, :3] @ common_axis(beta), np.zeros(3)])
        covered = False
        if prior_res(X).size:
            # Does the prior alone constrain v? Its residual change along v, scaled.
            d = 1e-3 * (_S * v)
            dr = (prior_res(se3.se3_exp(d) @ X) - prior_res(se3.se3_exp(-d) @ X)) / 2e-3
            covered = float(dr @ dr) > unobservable_sigma**-2
        if not covered:
            cols.append(v[:, None])
    N = np.hstack(cols)
    if N.shape[1]:
        U, sv, _ = np.linalg.svd(N, full_matrices=False)
        N = U[:, sv > 0.5]
    return N, eig_null


def _uncertainty(
    X: Array,
    N: Array,
    eig_null: Array,
    info: Array,
    residuals_at_solution: Callable[[], Array],
    n_free: int,
    weak_sigma: float,
    scale: float | None = None,
) -> tuple[Array, list[Direction], list[Direction]]:
    """Covariance and unobservable/weak directions of ``X = T_cam0_lrf`` at the solution.

    Args:
        X: (4, 4) ``T_cam0_lrf`` at the solution.
        N: (6, k) scaled basis of the unobservable directions (held at the start).
        eig_null: (6, m) scaled near-null eigenvectors of ``info``; any that is not a
            translation makes the problem degenerate.
        info: (6, 6) scaled information matrix of ``X``.
        residuals_at_solution: whitened residuals at the solution, evaluated only when the
            configuration is not degenerate.
        n_free: number of free parameters, for the residual's degrees of freedom.
        weak_sigma: one-sigma (in 1 cm / 1 mrad units) above which a direction is weak.
        scale: variance factor of the residuals; ``None`` estimates it from the residuals
            (their sum of squares over the degrees of freedom).

    Returns:
        ``(covariance (6, 6) over xi of T_cam0_lrf, unobservable, weak)``; the covariance is
        not yet symmetrised.
    """
    R = X[:3, :3]
    lam_max = float(max(np.linalg.eigvalsh(info)[-1], 1e-300))

    def direction(v: Array, lam: float) -> Direction:
        return scaled_direction(v, lam, _S, R, lam_max)

    bad = [direction(eig_null[:, j], float(eig_null[:, j] @ info @ eig_null[:, j]))
           for j in range(eig_null.shape[1])]
    bad = [d for d in bad if d.kind != "translation"]
    if bad:
        raise DegenerateConfigurationError(
            "motion-discrete: the image pairs leave the " + "; ".join(d.name for d in bad)
            + " unobservable; move the robot along curved paths or give a prior"
        )
    unobs = [direction(N[:, j], float(N[:, j] @ info @ N[:, j])) for j in range(N.shape[1])]
    lam_c, V_c = observable_eigen(info, N)
    weak = [direction(V_c[:, j], float(lam_c[j])) for j in range(lam_c.size)
            if lam_c[j] < weak_sigma**-2]
    if scale is None:
        r = residuals_at_solution()
        dof = max(r.size - n_free, 1)
        s2 = float(np.sum(r**2) / dof)
    else:
        s2 = float(scale)
    # Every direction in N is a translation here (any other null direction raised above).
    return eigen_covariance(lam_c, V_c, N, _S, s2), unobs, weak


def estimate_extrinsic_epipolar(
    pairs: Sequence[EpipolarPair],
    B_lrf: Array,
    X_init: Array,
    focal: float,
    *,
    prior: HandEyePrior | None = None,
    huber_px: float = 1.0,
    unobservable_sigma: float = 100.0,
    weak_sigma: float = 10.0,
    max_evaluations: int = 100,
) -> EpipolarSolution:
    """Step 2: ``X`` minimising eq. 15 over all pairs, fiducial motions ``B_lrf`` (M, 4, 4) fixed.

    Raises:
        DegenerateConfigurationError: a rotation direction of ``X`` is unobservable.
    """
    prior = prior or HandEyePrior()
    B = np.asarray(B_lrf, dtype=np.float64).reshape(-1, 4, 4)

    def prior_res(X: Array) -> Array:
        return _prior_residuals(prior, X)

    def residuals(X: Array, with_prior: bool = True) -> Array:
        r = [symmetric_epipolar(_camera_motion(X, Bj), p, focal)
             for Bj, p in zip(B, pairs, strict=True)]
        if with_prior:
            r.append(prior_res(X))
        return np.concatenate(r)

    def jacobian(X: Array, with_prior: bool) -> Array:
        """Numerical Jacobian w.r.t. a left perturbation in scaled units (central)."""
        cols = []
        for k in range(6):
            d = np.zeros(6)
            d[k] = 1e-3 * _S[k]
            rp = residuals(se3.se3_exp(d) @ X, with_prior)
            rm = residuals(se3.se3_exp(-d) @ X, with_prior)
            cols.append((rp - rm) / 2e-3)
        return np.stack(cols, axis=1)

    def null_basis(X: Array) -> tuple[Array, Array, Array]:
        J = jacobian(X, True)
        info = J.T @ J
        beta = np.array([se3.so3_log(Bj[:3, :3]) for Bj in B]).reshape(-1, 3)
        N, eig_null = _null_directions(info, X, beta, prior_res, unobservable_sigma, False)
        return N, eig_null, info

    N, eig_null, _ = null_basis(X_init)
    if N.shape[1]:
        U, _, _ = np.linalg.svd(N, full_matrices=True)
        Bc = U[:, N.shape[1]:]
    else:
        Bc = np.eye(6)

    def fun(z: Array) -> Array:
        return residuals(se3.se3_exp(_S * (Bc @ z)) @ X_init)

    sol = least_squares(fun, np.zeros(Bc.shape[1]), method="trf", loss="huber",
                        f_scale=huber_px, xtol=1e-12, ftol=1e-12, gtol=1e-12,
                        max_nfev=max_evaluations, diff_step=1e-6)
    X = se3.se3_exp(_S * (Bc @ sol.x)) @ X_init
    N, eig_null, info = null_basis(X)
    cov, unobs, weak = _uncertainty(X, N, eig_null, info, lambda: residuals(X, False),
                                    6 - N.shape[1], weak_sigma)
    return EpipolarSolution(
        T_cam0_lrf=X,
        covariance=0.5 * (cov + cov.T),
        mean_distance_px=mean_epipolar_distance(X, B, pairs, focal),
        unobservable=tuple(unobs),
        weak=tuple(weak),
        iterations=int(sol.nfev),
    )


def refine_fiducial_motion(
    pair: EpipolarPair,
    B_init: Array,
    B_odometry: Array,
    X: Array,
    focal: float,
    *,
    scans: tuple[Array, Array] | None = None,
    alpha: float = 1.0,
    k_fraction: float = 160.0 / 180.0,
    odometry_sigma: tuple[float, float] = (0.05, np.radians(2.0)),
    planar: bool = True,
) -> Array:
    """Step 3, eq. 17 for one motion: ``B`` minimising ``rho(B) + alpha sigma(B) + prior``.

    Args:
        pair: the image correspondences of this motion.
        B_init: (4, 4) current fiducial motion.
        B_odometry: (4, 4) odometry's motion (weak prior: the images fix no scale).
        X: (4, 4) current ``T_cam0_lrf``.
        focal: focal length, pixels.
        scans: (P0, P1) scan points before/after in the LRF frame, for the Hausdorff term.
        alpha: weight of the Hausdorff cost (pixels² per metre of eq. 16).
        odometry_sigma: (metres, radians) of the odometry prior.
        planar: optimise (x, y, yaw) only; otherwise all six parameters.
    """
    hd = _Pair(scans[0], scans[1], k_fraction, 10) if scans is not None else None
    st, sr = odometry_sigma

    def motion(p: Array) -> Array:
        if planar:
            return planar_transform(p)
        return se3.se3_exp(p) @ B_init

    t0 = float(np.linalg.norm(_camera_motion(X, B_init)[:3, 3]))

    def cost(p: Array) -> float:
        B = motion(p)
        A = _camera_motion(X, B)
        if float(np.linalg.norm(A[:3, 3])) < 0.5 * t0:
            # A vanishing camera baseline makes every epipolar line arbitrary, so eq. 15 can
            # be fitted by pointing the baseline anywhere: keep the baseline that was seen.
            return float("inf")
        rho = float(np.sum(symmetric_epipolar(A, pair, focal) ** 2))
        e = se3.se3_log(B @ se3.inverse(B_odometry))
        prior = float(np.sum((e[:3] / st) ** 2) + np.sum((e[3:] / sr) ** 2))
        sig = hd.cost(planar_pose(B)) if hd is not None and alpha > 0 else 0.0
        return rho + alpha * sig + prior

    p0 = planar_pose(B_init) if planar else np.zeros(6)
    scale = np.array([0.01, 0.01, 0.005]) if planar else np.r_[[0.01] * 3, [0.005] * 3]
    simplex = np.vstack([p0, p0 + np.diag(scale)])
    res = minimize(cost, p0, method="Nelder-Mead",
                   options={"initial_simplex": simplex, "xatol": 1e-8, "fatol": 1e-10,
                            "maxiter": 3000})
    p = res.x if res.fun <= cost(p0) else p0
    return motion(np.asarray(p, dtype=np.float64))


def iterate_discrete(
    pairs: Sequence[EpipolarPair],
    B_init: Array,
    B_odometry: Array,
    X_init: Array,
    focal: float,
    *,
    scans: Sequence[tuple[Array, Array]] | None = None,
    alpha: float = 1.0,
    prior: HandEyePrior | None = None,
    max_iterations: int = 5,
    tol: float = 1e-6,
    refine_motions: bool = True,
    planar: bool = True,
    odometry_sigma: tuple[float, float] = (0.05, np.radians(2.0)),
) -> tuple[EpipolarSolution, Array, list[dict[str, Any]]]:
    """Steps 2–4: alternate ``X`` (eq. 15) and the fiducial motions (eq. 17).

    Returns:
        the last :class:`EpipolarSolution`, the refined fiducial motions (M, 4, 4), and one
        record per iteration (mean epipolar distance before/after, change of ``X``).
    """
    if len(pairs) < 2:
        raise InsufficientDataError(
            f"motion-discrete needs at least 2 image pairs with correspondences, got {len(pairs)}"
        )
    B = np.array(B_init, dtype=np.float64)
    X = np.asarray(X_init, dtype=np.float64)
    history: list[dict[str, Any]] = []
    sol: EpipolarSolution | None = None
    for it in range(1, max_iterations + 1):
        before = mean_epipolar_distance(X, B, pairs, focal)
        sol = estimate_extrinsic_epipolar(pairs, B, X, focal, prior=prior)
        change = se3.se3_log(sol.T_cam0_lrf @ se3.inverse(X))
        X = sol.T_cam0_lrf
        after_x = sol.mean_distance_px
        if refine_motions:
            B = np.array([
                refine_fiducial_motion(
                    p, B[j], B_odometry[j], X, focal,
                    scans=None if scans is None else scans[j], alpha=alpha,
                    odometry_sigma=odometry_sigma, planar=planar)
                for j, p in enumerate(pairs)
            ])
        history.append({
            "iteration": it,
            "mean_epipolar_px_before": before,
            "mean_epipolar_px_after_extrinsic": after_x,
            "mean_epipolar_px_after_motions": mean_epipolar_distance(X, B, pairs, focal),
            "extrinsic_change_m": float(np.linalg.norm(change[:3])),
            "extrinsic_change_deg": float(np.degrees(np.linalg.norm(change[3:]))),
        })
        if np.linalg.norm(change[:3]) < tol and np.linalg.norm(change[3:]) < tol:
            break
    assert sol is not None
    # The last motion update moved the optimum of X a little: one more X step at the end.
    if refine_motions:
        sol = estimate_extrinsic_epipolar(pairs, B, X, focal, prior=prior)
    return sol, B, history


def _pair_spans(pairs: Sequence[EpipolarPair], M: int) -> list[tuple[int, int]]:
    """The fiducial steps ``(first, stop)`` of every pair, checked against ``M`` motions."""
    spans = []
    for j, p in enumerate(pairs):
        sp = (j, j + 1) if p.span is None else (int(p.span[0]), int(p.span[1]))
        if not 0 <= sp[0] < sp[1] <= M:
            raise InputFormatError(
                f"image pair {j}: span {sp} does not lie within the {M} fiducial motions"
            )
        spans.append(sp)
    return spans


def _robust_sigma(d: Array, floor: float) -> float:
    """Standard deviation of ``d`` from its median absolute value (Gaussian consistent)."""
    return max(1.4826 * float(np.median(np.abs(d))), floor) if d.size else floor


def _huber_weights(r: Array, k: float) -> Array:
    a = np.abs(r)
    return np.where(a <= k, 1.0, k / np.maximum(a, 1e-300))


def _huber_cost(r: Array, k: float) -> float:
    a = np.abs(r)
    return float(np.sum(np.where(a <= k, 0.5 * r**2, k * a - 0.5 * k**2)))


def _cauchy_weights(r: Array, k: float) -> Array:
    return 1.0 / (1.0 + (r / k) ** 2)


def _cauchy_cost(r: Array, k: float) -> float:
    return float(np.sum(0.5 * k**2 * np.log1p((r / k) ** 2)))


# Robust losses of the epipolar distances: (cost, IRLS weights), each of (residuals, scale).
_LOSSES = {"huber": (_huber_cost, _huber_weights), "cauchy": (_cauchy_cost, _cauchy_weights)}


def lag_window_meat(firsts: Sequence[int], V: Array, lag: int) -> Array:
    """(n, n) lag-window sum of time-ordered cluster scores (Newey–West, Bartlett weights).

    ``S = sum_g sum_h w(|f_g - f_h|) v_g v_h^T`` with ``w(l) = 1 - l / (lag + 1)`` for
    ``l <= lag`` and 0 beyond: clusters whose first frames are up to ``lag`` steps apart are
    taken as correlated, nearer ones more. ``lag = 0`` is the plain cluster sum
    ``sum_g v_g v_g^T``. Computed as ``sum_t u_t u_t^T / (lag + 1)`` over the windowed sums
    ``u_t = sum_{k=0..lag} v(t - k)`` (a cluster absent at a step counts as zero), which is
    positive semi-definite by construction and equals the weighted sum above.

    Args:
        firsts: (G,) first step of each cluster (distinct, non-negative).
        V: (G, n) the clusters' score vectors.
        lag: the window, in steps (>= 0).
    """
    f = np.asarray(firsts, dtype=np.int64)
    V = np.asarray(V, dtype=np.float64).reshape(f.size, -1)
    if lag == 0 or f.size == 0:
        return np.asarray(V.T @ V, dtype=np.float64)
    lo = int(f.min())
    Z = np.zeros((int(f.max()) - lo + 1 + 2 * lag, V.shape[1]))
    Z[f - lo + lag] = V
    # Windowed sums over lag + 1 consecutive steps, every window that holds a cluster.
    c = np.vstack([np.zeros((1, V.shape[1])), np.cumsum(Z, axis=0)])
    U = c[lag + 1:] - c[:-(lag + 1)]
    return np.asarray(U.T @ U / (lag + 1), dtype=np.float64)


def cluster_influences(
    H: Array, clusters: dict[int, tuple[Array, Array, Array]], kx: int
) -> tuple[list[int], Array]:
    """Each cluster's leave-one-out influence on the first ``kx`` parameters.

    ``d_g = (H - H_g)^-1 v_g``: the Newton step from the full solution to the one without
    cluster ``g`` (its score ``v_g`` and information ``H_g``). At the solution the fit has
    already absorbed part of every cluster's error, so its score ``v_g`` understates it
    (the leverage of the cluster's own parameters); the leave-one-out step puts that share
    back (the "CR3" or jackknife form of the cluster-robust covariance). Computed by the
    Woodbury identity on ``K = H^-1`` over the cluster's indices ``I`` only:
    ``(H - E A E^T)^-1 = K + K E A (I - E^T K E A)^-1 E^T K``.

    Args:
        H: (n, n) information at the solution (positive definite).
        clusters: first step -> ``(indices I (m,), score v_I (m,), information A (m, m))``.
        kx: how many leading parameters to return.

    Returns:
        ``(first steps in increasing order, D (G, kx) the influences)``.
    """
    K = np.linalg.inv(H)
    firsts = sorted(clusters)
    D = np.zeros((len(firsts), kx))
    for row, f in enumerate(firsts):
        idx, v, A = clusters[f]
        K_II = K[np.ix_(idx, idx)]
        y = np.linalg.solve(np.eye(idx.size) - K_II @ A, K_II @ v)
        D[row] = K[:kx, idx] @ (v + A @ y)
    return firsts, D


def _floored_information(C_model: Array, C_sand: Array, Bc: Array) -> Array:
    """(6, 6) scaled information from ``C_sand`` (kx, kx) floored at ``C_model``.

    Never more confident than the model: with few clusters the sandwich is itself noisy and
    can fall below it in some directions, which independent errors never justify. Take the
    larger of the two along each generalised eigen-direction.
    """
    Lc = np.linalg.cholesky(0.5 * (C_model + C_model.T))
    Li = np.linalg.inv(Lc)
    mu, W = np.linalg.eigh(Li @ C_sand @ Li.T)
    C = Lc @ W @ np.diag(np.maximum(mu, 1.0)) @ W.T @ Lc.T
    return np.asarray(Bc @ np.linalg.inv(C) @ Bc.T, dtype=np.float64)


def _sandwich_information(
    H: Array, S_model: Array, clusters: dict[int, tuple[Array, Array, Array]], kx: int,
    Bc: Array, lag: int, kind: str = "sandwich",
) -> Array:
    """(6, 6) scaled information of ``X`` whose inverse is the cluster-robust covariance,
    floored at ``H^-1``.

    ``kind="sandwich"``: ``H^-1 S H^-1`` with ``S = S_model + G / (G - 1) x`` the
    lag-window sum of the clusters' scores (``lag_window_meat``). ``kind="jackknife"``:
    ``H^-1 S_model H^-1`` plus the lag-window sum of the clusters' leave-one-out influences
    (``cluster_influences``).

    Args:
        H: (n, n) information over (``X``'s observable coordinates ``z``, the fiducial
            coordinates).
        S_model: (n, n) the terms taken as modelled (fiducial measurements, priors).
        clusters: first step -> ``(indices (m,), summed score (m,), summed information
            (m, m))`` of the image pairs starting there.
        kx: number of ``X`` coordinates (the first ``kx`` of ``H``).
        Bc: (6, kx) basis of the observable directions of ``X`` (scaled).
        lag: the lag window over the first steps (``lag_window_meat``).
        kind: ``"sandwich"`` or ``"jackknife"``.
    """
    H_inv = np.asarray(np.linalg.inv(H), dtype=np.float64)
    C_model = H_inv[:kx, :kx]
    G = len(clusters)
    if kind == "jackknife":
        firsts, D = cluster_influences(H, clusters, kx)
        C_sand = (H_inv @ S_model @ H_inv)[:kx, :kx] + lag_window_meat(firsts, D, lag)
        return _floored_information(C_model, C_sand, Bc)
    firsts = sorted(clusters)
    V = np.zeros((G, H.shape[0]))
    for row, f in enumerate(firsts):
        idx, v, _ = clusters[f]
        V[row, idx] = v
    # G / (G - 1): the usual small-sample correction of the cluster sums (they are taken
    # about the fitted, not the true, parameters).
    S = S_model + lag_window_meat(firsts, V, lag) * (G / max(G - 1, 1))
    C_sand = (H_inv @ S @ H_inv)[:kx, :kx]
    return _floored_information(C_model, C_sand, Bc)


def joint_discrete(
    pairs: Sequence[EpipolarPair],
    B_meas: Array,
    X_init: Array,
    focal: float,
    *,
    planar: bool,
    sigma_px: float = 0.5,
    fiducial_sigma: tuple[float, float] = (0.005, np.radians(0.1)),
    prior: HandEyePrior | None = None,
    huber: float = 3.0,
    loss: str = "huber",
    estimate_sigma: bool = True,
    estimate_fiducial_sigma: bool = False,
    estimate_image_scale: bool = False,
    fiducial_sigma_floor: tuple[float, float] = (2e-4, np.radians(0.005)),
    fiducial_sigma_iterations: int = 8,
    fiducial_sigma_prior_dof: float = 0.0,
    covariance: str = "sandwich",
    covariance_lag: int = 0,
    unobservable_sigma: float = 100.0,
    weak_sigma: float = 10.0,
    max_evaluations: int = 100,
) -> tuple[EpipolarSolution, Array]:
    """``X`` and every fiducial motion at once: eq. 15 plus the fiducial measurements.

    The alternation of §4.1.2 is block-coordinate descent on ``rho + alpha sigma``; with the
    fiducial motions measured to ``fiducial_sigma`` (scan matching, odometry) this solves the
    same problem jointly (a maximum-likelihood estimate)::

        sum_pairs sum_k (d_k / s_p)^2 / 2  +  sum_j |B_j (-) B_j_meas|^2 / sigma^2

    so that errors of the fiducial motions are not blamed on ``X``. ``d_k`` are the two
    symmetric epipolar distances of a correspondence (eq. 15); they are nearly equal, so each
    correspondence counts once (the ``/ 2``). A pair may span several fiducial steps
    (:attr:`EpipolarPair.span`); its motion is then the product of the per-step motions.
    Gauss–Newton / Levenberg–Marquardt with Huber weights, on normal equations built pair by
    pair (each pair touches ``X`` and its own steps only).

    Uncertainty: with ``estimate_sigma`` the distance noise ``s_p`` of each pair is taken
    from its residuals at the solution (median absolute value) rather than assumed, the fit
    is repeated with those weights, and ``X``'s covariance is the Schur complement of the
    full information (fiducial motions marginalised) without a further global scale, which
    would wrongly rescale the fiducial measurements' share too. Without it the pairs keep
    the relative weights ``sigma_px`` gives them, and one factor of all of them (the
    variance factor of the image distances after a first fit) is estimated and the fit
    repeated; the fiducial rows keep their weights.

    With ``estimate_fiducial_sigma`` the fiducial noise is estimated the same way, since a
    wrong ``fiducial_sigma`` makes the covariance wrong in the directions the fiducial
    motions decide (variance-component estimation, Förstner's form): at the solution, the
    whitened fiducial residuals ``v_i = b_i / sigma`` of a group (translation rows, rotation
    rows) and their redundancy numbers ``r_i = 1 - (H^-1)_ii`` (the hat-matrix diagonal of a
    unit-weight prior row is ``(H^-1)_ii``) give ``sigma^2 <- sigma^2 sum v^2 / sum r``;
    optionally the given value enters as ``n0 = fiducial_sigma_prior_dof`` pseudo-residuals,
    ``sigma^2 <- (n0 sigma_given^2 + sigma^2 sum v^2) / (n0 + sum r)`` (default 0: a given
    value far too large would otherwise pull the estimate up for many residuals' worth).
    A row the images do not check (the translation along the camera's direction of travel,
    which only the fiducial motion measures) has ``r_i ~ 0`` and no say. The estimate is
    repeated with the new weights until it changes by less than 2 %; it is never taken
    below ``fiducial_sigma_floor``, and a group the images do not check at all (redundancy
    below 0.1) keeps the given value. A sigma given far too small starts with a small
    redundancy (the measurement decides its rows alone); the estimate still grows it, and
    the redundancy with it.

    With ``estimate_image_scale`` the image pairs get a variance component too, at the level
    of their camera motions: rendered and real tracks carry an error field shared by a
    pair's points (patch deformation, aliasing), so a pair's camera motion is several times
    less certain than its independent-looking point residuals say, and ``s_p`` cannot show
    it. Each pair's own best motion (one Gauss-Newton step on the pair alone from the joint
    solution, 5 degrees of freedom) is compared with the joint one: ``q_p = g_A^T H_A^+
    g_A`` against its redundancy ``r_p = 5 - tr(H^-1 J_p^T W J_p)``, and every pair's
    weight is divided by ``sum q / sum r`` (estimated together with the fiducial noise, the
    two groups having different redundancy patterns; never below 1). Pairs several frames
    apart overlap the consecutive ones, so the image motions check each other even with
    exact fiducial motions.

    Args:
        pairs: correspondences (normalised coordinates) per image pair.
        B_meas: (M, 4, 4) measured fiducial motions, one per step.
        X_init: (4, 4) starting ``T_cam0_lrf`` (unobservable directions are held there).
        planar: fiducial motions are (x, y, yaw) only.
        sigma_px: distance noise per correspondence (pixels): the start of the estimate
            with ``estimate_sigma``, else the relative weight of every pair (their common
            scale is estimated).
        fiducial_sigma: (metres, radians) per step and axis.
        huber: Huber threshold (Cauchy scale with ``loss="cauchy"``) in standard
            deviations of the distance.
        loss: ``"huber"`` or ``"cauchy"`` (redescending: a distance far beyond ``huber``
            loses nearly all its weight, where Huber's keeps ``huber / |r|``).
        estimate_sigma: estimate each pair's distance noise from its residuals.
        estimate_fiducial_sigma: estimate the fiducial noise (translation and rotation
            separately) from the fiducial residuals by variance-component estimation,
            starting from ``fiducial_sigma``; see below.
        estimate_image_scale: estimate the variance factor of the image pairs' camera
            motions (above); 1 otherwise.
        fiducial_sigma_floor: (metres, radians) below which the estimate is not taken.
        fiducial_sigma_iterations: at most this many re-estimations (each a re-solve).
        fiducial_sigma_prior_dof: how many residuals' worth of weight the given
            ``fiducial_sigma`` keeps in the estimate.
        covariance: ``"sandwich"`` (cluster-robust: image pairs grouped by their first
            frame, see ``sandwich_information`` below), ``"jackknife"`` (the same clusters,
            each counted by its leave-one-out influence on ``X``, ``cluster_influences``:
            the fit absorbs part of every cluster's error into its own fiducial steps, which
            the plain sandwich then misses) or ``"model"`` (the inverse of the information,
            every correspondence independent).
        covariance_lag: lag window of the cluster-robust covariance, in steps: clusters
            whose first frames are up to this many steps apart are taken as correlated
            (Bartlett weights, ``lag_window_meat``), for track errors shared by pairs with
            neighbouring first frames (a corner tracked in overlapping pairs). 0 (default):
            clusters independent, as before.

    Returns:
        the solution for ``X`` and the refined fiducial motions (M, 4, 4).

    Raises:
        DegenerateConfigurationError: a rotation direction of ``X`` is unobservable.
        InputFormatError: a pair's span lies outside the motions, an unknown
            ``covariance`` or ``loss``, or a ``covariance_lag`` that is not a whole number
            >= 0.
    """
    if covariance not in ("sandwich", "jackknife", "model"):
        raise InputFormatError(
            f"covariance: 'sandwich', 'jackknife' or 'model', got {covariance!r}"
        )
    if loss not in _LOSSES:
        raise InputFormatError(f"loss: one of {sorted(_LOSSES)}, got {loss!r}")
    if isinstance(covariance_lag, bool) or not isinstance(covariance_lag, (int, np.integer)) \
            or covariance_lag < 0:
        raise InputFormatError(
            "covariance_lag: a whole number of frames >= 0 (0: pairs clustered by their first "
            f"frame only), got {covariance_lag!r}"
        )
    covariance_lag = int(covariance_lag)
    loss_cost, loss_weights = _LOSSES[loss]
    prior = prior or HandEyePrior()
    Bm = np.asarray(B_meas, dtype=np.float64).reshape(-1, 4, 4)
    M = Bm.shape[0]
    P = len(pairs)
    if P < 2:
        raise InsufficientDataError(
            f"motion-discrete needs at least 2 image pairs with correspondences, got {P}"
        )
    spans = _pair_spans(pairs, M)
    nb = 3 if planar else 6
    st, sr = fiducial_sigma
    b_sig = np.array([st, st, sr]) if planar else np.array([st] * 3 + [sr] * 3)
    b_sig = b_sig.astype(np.float64)
    given = b_sig.copy()
    t_cols = np.array([0, 1]) if planar else np.array([0, 1, 2])
    r_cols = np.array([2]) if planar else np.array([3, 4, 5])
    base = [planar_pose(B) for B in Bm]
    # Variance factor of the image pairs' camera motions over what their point residuals
    # say (one element, so the closures below see its updates); 1 unless estimated.
    img_var = [1.0]
    h = 1e-6
    root2 = np.sqrt(2.0)

    def motion(j: int, b: Array) -> Array:
        """Step j's motion for the correction ``b`` (nb,), metres / radians."""
        if planar:
            return planar_transform(base[j] + b)
        return se3.se3_exp(b) @ Bm[j]

    def prior_res(X: Array) -> Array:
        return _prior_residuals(prior, X)

    def chain(steps: Sequence[Array], first: int, stop: int) -> Array:
        T = steps[first]
        for j in range(first + 1, stop):
            T = T @ steps[j]
        return T

    def pair_distances(X: Array, X_inv: Array, Bp: Array, p: int) -> Array:
        return symmetric_epipolar(X @ Bp @ X_inv, pairs[p], focal)

    def cost(X: Array, b: Array, sig: Array, hub: float) -> float:
        X_inv = se3.inverse(X)
        steps = [motion(j, b[j]) for j in range(M)]
        c = 0.0
        for p, (f0, f1) in enumerate(spans):
            r = pair_distances(X, X_inv, chain(steps, f0, f1), p) / (sig[p] * root2)
            c += loss_cost(r, hub)
        return (c / img_var[0] + 0.5 * float(np.sum((b / b_sig) ** 2))
                + 0.5 * float(np.sum(prior_res(X) ** 2)))

    def step_jacobian(j: int, b: Array) -> Array:
        """(6, nb): left perturbation of step j's motion per unit change of ``b_j``."""
        if planar:
            x, y = base[j][0] + b[0], base[j][1] + b[1]
            L = np.zeros((6, 3))
            L[0, 0] = L[1, 1] = 1.0
            # Turning about the frame's z at a fixed translation: rho = -e_z x t.
            L[:, 2] = [y, -x, 0.0, 0.0, 0.0, 1.0]
            return L
        return se3.se3_left_jacobian(b)

    def normal_equations(
        X: Array, Bc: Array, b: Array, sig: Array, hub: float,
        scores: list[tuple[int, Array, Array]] | None = None,
        pair_stats: list[tuple[Array, Array, Array, Array]] | None = None,
    ) -> tuple[Array, Array]:
        """``(H, g)`` over (the X coordinates ``z`` of ``Exp(_S * Bc z) X``, the M * nb
        fiducial ones in units of b_sig).

        Per pair, the distances are differentiated numerically with respect to a left
        perturbation of the camera motion ``A = X C X^-1`` only (6 columns); the chain rule
        takes them to ``X`` (``dA = (I - Ad_A) dX``) and to each step ``j`` of the span
        (``dA = Ad_X Ad_P dB_j`` with ``P`` the steps before ``j``). ``scores`` collects
        each pair's gradient ``(first step, parameter indices, J^T W r)``; ``pair_stats``
        each pair's ``(parameter indices, J^T W J, J_A^T W J_A, J_A^T W r)``, the last two
        over the pair's own camera motion (see ``image_component``).
        """
        kx = Bc.shape[1]
        n = kx + M * nb
        H = np.zeros((n, n))
        g = np.zeros(n)
        X_inv = se3.inverse(X)
        Ad_X = se3.adjoint(X)
        SBc = _S[:, None] * Bc
        steps = [motion(j, b[j]) for j in range(M)]
        L = [step_jacobian(j, b[j]) * b_sig[None, :] for j in range(M)]
        # The motion itself, then its left perturbations by +h and -h along each axis.
        E_pm = np.stack([np.eye(4)] + [se3.se3_exp(h * e) for e in np.eye(6)]
                        + [se3.se3_exp(-h * e) for e in np.eye(6)])
        for p, (f0, f1) in enumerate(spans):
            w_p = 1.0 / (sig[p] * root2)
            A = X @ chain(steps, f0, f1) @ X_inv
            d = symmetric_epipolar_stack(E_pm @ A, pairs[p], focal)
            r = d[0] * w_p
            J_A = (d[1:7] - d[7:13]).T * (w_p / (2 * h))
            blocks = [J_A @ ((np.eye(6) - se3.adjoint(A)) @ SBc)]
            Pm = np.eye(4)
            for j in range(f0, f1):
                blocks.append(J_A @ (Ad_X @ se3.adjoint(Pm) @ L[j]))
                Pm = Pm @ steps[j]
            J = np.hstack(blocks)
            idx = np.r_[np.arange(kx), kx + np.arange(f0 * nb, f1 * nb)]
            # Huber weights on the point scale, the pair's weight over its motion-level
            # variance factor (image_component).
            w = loss_weights(r, hub) / img_var[0]
            H[np.ix_(idx, idx)] += J.T @ (J * w[:, None])
            g[idx] += J.T @ (w * r)
            if scores is not None:
                scores.append((f0, idx, J.T @ (w * r)))
            if pair_stats is not None:
                pair_stats.append((idx, J.T @ (J * w[:, None]), J_A.T @ (J_A * w[:, None]),
                                   J_A.T @ (w * r)))
        # Fiducial measurements: residual b / b_sig, identity Jacobian in these units.
        H[kx:, kx:] += np.eye(M * nb)
        g[kx:] += (b / b_sig).reshape(-1)
        r_pr = prior_res(X)
        if r_pr.size:
            Jp = np.stack([(prior_res(se3.se3_exp(h * SBc[:, k]) @ X)
                            - prior_res(se3.se3_exp(-h * SBc[:, k]) @ X)) / (2 * h)
                           for k in range(kx)], axis=1)
            H[:kx, :kx] += Jp.T @ Jp
            g[:kx] += Jp.T @ r_pr
        return H, g

    def x_information(X: Array, b: Array, sig: Array, hub: float) -> Array:
        """(6, 6) information of ``X`` (scaled left perturbation), fiducial motions
        marginalised (Schur complement)."""
        H, _ = normal_equations(X, np.eye(6), b, sig, hub)
        Hxx, Hxb, Hbb = H[:6, :6], H[:6, 6:], H[6:, 6:]
        return np.asarray(Hxx - Hxb @ np.linalg.solve(Hbb, Hxb.T), dtype=np.float64)

    def sandwich_information(X: Array, b: Array, sig: Array) -> Array:
        """(6, 6) scaled information of ``X`` whose inverse is the cluster-robust
        ("sandwich") covariance ``H^-1 S H^-1``, the image pairs clustered by their first
        frame, the fiducial and prior terms taken as modelled.

        Rendered and real images have tracking errors that correlate within a pair and
        between pairs sharing a reference frame (aliasing, the same patches); the model
        information counts every correspondence as independent and is then over-confident
        wherever the images, not the fiducial motions, decide. Computed on the observable
        coordinates ``Bc`` (unobservable directions get no information). With
        ``covariance_lag`` > 0 neighbouring first frames' clusters enter together (a lag
        window); with ``covariance="jackknife"`` each cluster by its leave-one-out
        influence (``_sandwich_information``).
        """
        scores: list[tuple[int, Array, Array]] = []
        stats: list[tuple[Array, Array, Array, Array]] = []
        H, _ = normal_equations(X, Bc, b, sig, huber, scores, stats)
        H_img = H.copy()
        H_img[kx:, kx:] -= np.eye(M * nb)  # the fiducial measurements' share
        S = H - H_img  # modelled terms: fiducial measurements (and X priors below)
        r_pr = prior_res(X)
        if r_pr.size:
            SBc = _S[:, None] * Bc
            Jp = np.stack([(prior_res(se3.se3_exp(h * SBc[:, k]) @ X)
                            - prior_res(se3.se3_exp(-h * SBc[:, k]) @ X)) / (2 * h)
                           for k in range(kx)], axis=1)
            S[:kx, :kx] += Jp.T @ Jp
        # Per first step: the union of its pairs' parameter indices, summed score and
        # information over them.
        union: dict[int, Array] = {}
        for first, idx, _ in scores:
            union[first] = np.union1d(union.get(first, idx), idx)
        clusters = {f: (u, np.zeros(u.size), np.zeros((u.size, u.size)))
                    for f, u in union.items()}
        for (first, idx, gp), (_, JtJ, _, _) in zip(scores, stats, strict=True):
            u, v_f, A_f = clusters[first]
            loc = np.searchsorted(u, idx)
            v_f[loc] += gp
            A_f[np.ix_(loc, loc)] += JtJ
        return _sandwich_information(H, S, clusters, kx, Bc, covariance_lag, covariance)

    def beta_of(b: Array) -> Array:
        return np.array([se3.so3_log(motion(j, b[j])[:3, :3]) for j in range(M)]).reshape(-1, 3)

    sig = np.full(P, float(sigma_px))
    b = np.zeros((M, nb))
    info0 = x_information(X_init, b, sig, np.inf)
    N, _ = _null_directions(info0, X_init, beta_of(b), prior_res, unobservable_sigma, planar)
    if N.shape[1]:
        U, _, _ = np.linalg.svd(N, full_matrices=True)
        Bc = U[:, N.shape[1]:]
    else:
        Bc = np.eye(6)
    kx = Bc.shape[1]

    def solve(
        X0: Array, b0: Array, sig: Array, hub: float, max_iterations: int
    ) -> tuple[Array, Array, int]:
        """Levenberg–Marquardt from ``(X0, b0)`` with Huber threshold ``hub``."""
        X, b = X0, b0.copy()
        c = cost(X, b, sig, hub)
        lam = 1e-3
        it = 0
        for it in range(1, max_iterations + 1):  # noqa: B007 - the count is reported
            def x_of(d: Array, X: Array = X) -> Array:
                return se3.se3_exp(_S * (Bc @ d)) @ X

            H, g = normal_equations(X, Bc, b, sig, hub)
            D = np.diag(np.maximum(np.diag(H), 1e-12))
            improved = False
            for _ in range(10):
                dx = np.asarray(np.linalg.solve(H + lam * D, -g), dtype=np.float64)
                X_new = x_of(dx[:kx])
                b_new = b + dx[kx:].reshape(M, nb) * b_sig
                c_new = cost(X_new, b_new, sig, hub)
                if c_new <= c:
                    improved = True
                    break
                lam *= 4.0
            if not improved:
                break
            rel = (c - c_new) / max(c, 1e-300)
            X, b, c = X_new, b_new, c_new
            lam = max(lam / 3.0, 1e-9)
            if float(np.max(np.abs(dx))) < 1e-10 or rel < 1e-14:
                break
        return X, b, it

    def distances(X: Array, b: Array) -> list[Array]:
        X_inv = se3.inverse(X)
        steps = [motion(j, b[j]) for j in range(M)]
        return [pair_distances(X, X_inv, chain(steps, f0, f1), p)
                for p, (f0, f1) in enumerate(spans)]

    def estimated(X: Array, b: Array) -> Array:
        # The floor keeps noise-free data from weighting the images infinitely.
        return np.array([_robust_sigma(d, 1e-4) for d in distances(X, b)])

    def rescaled(X: Array, b: Array, sig: Array) -> Array:
        """``sig`` (P,) times one factor: the root of the image distances' sum of squares
        at ``(X, b)`` over their degrees of freedom (floored like ``estimated``)."""
        d = np.concatenate([dp / (sig[p] * root2) for p, dp in enumerate(distances(X, b))])
        dof = max(d.size / 2.0 - kx - M * nb, 1.0)
        return np.asarray(np.maximum(sig * np.sqrt(float(np.sum(d**2)) / dof), 1e-4))

    def fiducial_components(X: Array, b: Array, sig: Array) -> tuple[Array, tuple[float, float]]:
        """Variance-component estimate of ``b_sig`` (nb,) at ``(X, b)`` and the redundancy
        of the translation and rotation rows (see the docstring)."""
        H, _ = normal_equations(X, Bc, b, sig, huber)
        r_diag = 1.0 - np.diag(np.linalg.inv(H))[kx:].reshape(M, nb)
        v2 = (b / b_sig) ** 2
        out = b_sig.copy()
        red = []
        floor_of = (float(fiducial_sigma_floor[0]), float(fiducial_sigma_floor[1]))
        for cols, floor in ((t_cols, floor_of[0]), (r_cols, floor_of[1])):
            rs = float(np.sum(r_diag[:, cols]))
            red.append(rs)
            if rs < _MIN_REDUNDANCY:
                continue  # the images check nothing of this group: keep the value given
            s_cur, s_given = float(b_sig[cols[0]]), float(given[cols[0]])
            # With n0 > 0 the given sigma counts as n0 observations of the variance (a
            # conjugate prior), which steadies an estimate from little redundancy.
            n0 = float(fiducial_sigma_prior_dof)
            var = (n0 * s_given**2 + s_cur**2 * float(np.sum(v2[:, cols]))) / (n0 + rs)
            out[cols] = max(float(np.sqrt(var)), floor)
        return out, (red[0], red[1])

    def image_component(X: Array, b: Array, sig: Array) -> tuple[float, float]:
        """Variance factor of the image pairs at the level of their camera motions, and the
        redundancy of those motions (see the docstring).

        A pair's own best motion ``A_p`` (5 degrees of freedom: the epipolar geometry fixes
        no length) differs from the joint solution's by ``delta = -H_A^+ g_A``; its squared
        whitened size ``q_p = g_A^T H_A^+ g_A`` and its redundancy ``r_p = rank H_A -
        tr(H^-1 J_p^T W J_p)`` give ``factor <- factor sum q / sum r``. The point residuals
        cannot show this: a track error field shared by a pair's points moves the pair's
        motion while each point still looks as noisy as any other.
        """
        stats: list[tuple[Array, Array, Array, Array]] = []
        H, _ = normal_equations(X, Bc, b, sig, huber, pair_stats=stats)
        H_inv = np.linalg.inv(H)
        q = red = 0.0
        for idx, JtJ, H_A, g_A in stats:
            lam, V = np.linalg.eigh(H_A)
            keep = lam > 1e-9 * max(float(lam[-1]), 1e-300)
            z = V[:, keep].T @ g_A
            q += float(np.sum(z**2 / lam[keep]))
            red += float(np.count_nonzero(keep)) - float(np.sum(H_inv[np.ix_(idx, idx)] * JtJ))
        if red < _MIN_REDUNDANCY:
            return img_var[0], red
        return max(img_var[0] * q / red, 1.0), red

    # Graduated robustness: a start far from the solution makes many residuals look like
    # outliers, and a tight Huber threshold would then settle on a wrong subset.
    X, b, n1 = solve(X_init, b, sig, 10.0 * huber, max_evaluations)
    n_eval = n1
    if estimate_sigma:
        sig = estimated(X, b)
    X, b, n2 = solve(X, b, sig, huber, max_evaluations)
    n_eval += n2
    # Once more with the image weights of the final residuals. With estimate_sigma, each
    # pair's noise again: the first estimate was taken with the wide Huber threshold, before
    # the outliers lost their pull. Without it the pairs keep the relative weights sigma_px
    # gives them, and their common scale is the variance factor of the image distances.
    # Scaling the whole covariance by that factor instead would also scale the fiducial
    # rows, measurements of known noise: a sigma_px told 2.4x too large left the NEES at 20,
    # one told 2x too small at 1.5.
    sig = estimated(X, b) if estimate_sigma else rescaled(X, b, sig)
    X, b, n3 = solve(X, b, sig, huber, max_evaluations)
    n_eval += n3
    redundancy = (float("nan"), float("nan"))
    img_redundancy = float("nan")
    if (estimate_fiducial_sigma or estimate_image_scale) and max_evaluations > 0:
        for _ in range(max(int(fiducial_sigma_iterations), 0)):
            change = 0.0
            if estimate_image_scale:
                new_var, img_redundancy = image_component(X, b, sig)
            if estimate_fiducial_sigma:
                new_sig, redundancy = fiducial_components(X, b, sig)
                change = float(np.max(np.abs(new_sig / b_sig - 1.0)))
                b_sig[:] = new_sig
            if estimate_image_scale:
                change = max(change, abs(float(np.sqrt(new_var / img_var[0])) - 1.0))
                img_var[0] = new_var
            if estimate_sigma:
                sig = estimated(X, b)
            X, b, n4 = solve(X, b, sig, huber, max_evaluations)
            n_eval += n4
            if change < 0.02:
                break
    if estimate_fiducial_sigma and not np.isfinite(redundancy[0]):
        _, redundancy = fiducial_components(X, b, sig)
    info = x_information(X, b, sig, huber)
    N, eig_null = _null_directions(info, X, beta_of(b), prior_res, unobservable_sigma, planar)
    info_cov = info
    if covariance in ("sandwich", "jackknife"):
        info_cov = sandwich_information(X, b, sig)
    cov, unobs, weak = _uncertainty(X, N, eig_null, info_cov, lambda: np.zeros(0),
                                    kx + M * nb, weak_sigma, scale=1.0)
    B = np.array([motion(j, b[j]) for j in range(M)])
    mean_d = float(np.mean(np.abs(np.concatenate(distances(X, b)))))
    return EpipolarSolution(
        T_cam0_lrf=X,
        covariance=0.5 * (cov + cov.T),
        mean_distance_px=mean_d,
        unobservable=tuple(unobs),
        weak=tuple(weak),
        iterations=n_eval,
        sigma_px=tuple(float(v) for v in sig),
        fiducial_sigma=(float(b_sig[t_cols[0]]), float(b_sig[r_cols[0]])),
        fiducial_redundancy=redundancy,
        image_variance_factor=float(img_var[0]),
        image_redundancy=img_redundancy,
    ), B
