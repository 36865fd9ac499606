"""Line scans along the flattest directions of a quadratic fitted around a pose.

A local search stops on any bump. On the flat ridge of a statistical cost (a camera's
translation down against its pitch, which leaves points at one depth in place) MI has bumps
about 10⁻⁴ high (on a value of about 0.2) a few millimetres apart, and compass steps of any
size stop on them, also along the Fisher information's axes, which need not follow the
ridge (the information sees only the cost's local gradients). A quadratic fitted by least
squares to the cost over a box a few steps wide sees through the bumps: its flattest
directions are the ridge, and a scan along them finds where the ridge is higher, or the
fit's own top along them (:func:`quadratic_peak`) is taken as the estimate: the bumps are
the statistic's sampling noise, and the best of them is a noisier estimate than the top of
the smooth peak they sit on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from camlidar.optim.pose_search import BatchObjective, PoseChart

__all__ = ["HALF_WIDTH", "QuadraticFit", "RidgeScan", "quadratic_fit", "quadratic_peak",
           "ridge_scan"]

F64 = NDArray[np.float64]

_IU = np.triu_indices(6)

# The widest box along the flattest directions, chart units: the ridge scan's reach and
# the peak fit's second box by default (the methods' default too).
HALF_WIDTH = 2.5


def _design(S: F64) -> F64:
    """(M, 28) columns of a full quadratic in the (M, 6) coordinates ``S``: 1, s_i, s_i s_j
    (i <= j)."""
    Q = S[:, :, None] * S[:, None, :]
    return np.hstack([np.ones((S.shape[0], 1)), S, Q[:, _IU[0], _IU[1]]])


def _coefficients(S: F64, values: F64) -> F64:
    """The (28,) least-squares coefficients (:func:`_design`'s columns) of the quadratic
    through the finite ``values`` (M,) at (M, 6) chart coordinates ``S``; fewer than 28
    finite ones raise ``ValueError``."""
    ok = np.isfinite(values)
    if int(np.count_nonzero(ok)) < 28:
        raise ValueError("quadratic_fit: fewer than 28 finite samples for 28 coefficients")
    coef, *_ = np.linalg.lstsq(_design(S[ok]), values[ok], rcond=None)
    return np.asarray(coef, dtype=np.float64)


def _gradient_hessian(coef: F64) -> tuple[F64, F64]:
    """(gradient (6,), Hessian (6, 6)) at the origin of the quadratic with coefficients
    ``coef`` (28,)."""
    H = np.zeros((6, 6))
    H[_IU] = coef[7:]
    # q_ij s_i s_j with i < j is H_ij s_i s_j / 2 counted twice; q_ii s_i² is H_ii s_i² / 2
    H = H + H.T
    return np.asarray(coef[1:7], dtype=np.float64), H


def quadratic_fit(S: F64, values: F64) -> tuple[F64, F64]:
    """Least-squares quadratic through ``values`` (M,) at (M, 6) chart coordinates ``S``.

    Returns (gradient (6,), Hessian (6, 6)) at the chart's origin. Samples with non-finite
    values (outside the search bounds, too few votes) are left out; fewer than 28 finite
    ones raise ``ValueError``.
    """
    return _gradient_hessian(_coefficients(S, values))


@dataclass(frozen=True)
class RidgeScan:
    """The point a ridge scan or a peak fit chose: chart coordinates ``s`` (6,), its
    ``value``, the ``evaluations`` it took, and, from a ridge scan, the
    :class:`QuadraticFit` about the chart's origin it scanned along (``None`` from a peak
    fit); from a peak fit, how many of its flat directions had a top it ``resolved`` (0
    from a ridge scan)."""

    s: F64
    value: float
    evaluations: int
    fit: QuadraticFit | None = None
    resolved: int = 0


def ridge_scan(
    f: BatchObjective,
    chart: PoseChart,
    rng: np.random.Generator,
    radius: float = 1.5,
    samples: int = 120,
    half_width: float = HALF_WIDTH,
    step: float = 0.1,
    directions: int = 2,
    refine: bool = True,
) -> RidgeScan:
    """Scan ``f`` along the ``directions`` flattest axes of a quadratic fitted around ``chart``.

    The quadratic is fitted to ``samples`` points drawn uniformly from the box ``±radius``
    (chart units: 1 = 1 cm / 0.1 deg at the default scale) about the chart's origin. With
    ``refine`` it is fitted again to ``samples`` points in a box along that fit's
    eigenvectors, its half-widths following their curvatures (``_refined_radii``): a peak
    that flattens away from its top tilts the first fit. The scan takes points ``step``
    apart over ``±half_width`` along each of the last fit's ``directions`` eigenvectors of
    largest (least negative) curvature. Each fit's samples and the scan are one batch each.
    Returns the best point scored (the fits' samples included), the origin (``s`` = 0) when
    nothing scored higher than it.
    """
    fit = _fit_about(f, chart, rng, radius, samples, half_width, refine)
    if fit.coef is None:
        return RidgeScan(np.zeros(6), fit.origin_value, fit.evaluations, fit)
    # ascending: the flattest directions (least negative) last
    _, V = np.linalg.eigh(_gradient_hessian(fit.coef)[1])
    t = np.arange(-half_width, half_width + 0.5 * step, step)
    t = t[np.abs(t) > 0.5 * step]  # the origin is scored already
    line = np.vstack([t[:, None] * V[:, -1 - i][None] for i in range(directions)])
    # every point scored, the scan's lines first (a tie goes to them), then the fits' samples
    P = np.vstack([line, *fit.points])
    pv = np.concatenate([np.asarray(chart.evaluate(f, line), dtype=np.float64), *fit.values])
    evals = fit.evaluations + line.shape[0]
    k = int(np.argmax(np.where(np.isfinite(pv), pv, -np.inf)))
    if pv[k] > fit.origin_value:
        return RidgeScan(P[k], float(pv[k]), evals, fit)
    return RidgeScan(np.zeros(6), fit.origin_value, evals, fit)


def quadratic_peak(
    f: BatchObjective,
    chart: PoseChart,
    rng: np.random.Generator,
    radius: float = 1.5,
    samples: int = 120,
    half_width: float = HALF_WIDTH,
    directions: int = 2,
    fit: QuadraticFit | None = None,
) -> RidgeScan:
    """The top of a quadratic fitted around ``chart`` along its ``directions`` flattest axes.

    The two fits are :func:`ridge_scan`'s (``samples`` points each, the second in a box
    shaped by the first's curvatures, at most ``half_width`` chart units). Along each of the
    last fit's ``directions`` eigenvectors of largest (least negative) curvature the point
    moves to the fit's top when that top lies ``_TOP_SE`` standard errors (the bumps'
    scatter about the fit, carried to the top by :func:`_top_along`) inside the fitted
    samples' half-width along it (``sqrt(3)`` times their RMS coordinate along it, a
    uniform spread's half-width). A direction whose fitted curvature is not negative, or
    whose top the fit does not resolve inside its samples, is left alone (on KITTI the
    statistic keeps rising along the optical axis, and the fit's top there lay 0.7-8 units
    out, 0.3-1.4 units uncertain; in simulation within 1.1, 0.01-0.03), and so are the
    steeper directions, which a local search resolves and a fit over a box this wide would
    blur. Returns that point and its value, or the origin when the fit failed (fewer than
    28 finite samples) or the point scores non-finite (outside the search's bounds), and
    in ``resolved`` how many of the ``directions`` had their top taken.

    ``fit``: a fit already made about this chart's origin (a :func:`ridge_scan`'s that
    found nothing higher), used instead of sampling again (``rng``, ``radius``,
    ``samples`` and ``half_width`` unused) unless it failed; the evaluations then count
    only the top's.
    """
    n0 = 0
    if fit is None or fit.coef is None:
        fit = _fit_about(f, chart, rng, radius, samples, half_width, True)
        n0 = fit.evaluations
    if fit.coef is None:
        return RidgeScan(np.zeros(6), fit.origin_value, n0)
    w, V = np.linalg.eigh(_gradient_hessian(fit.coef)[1])
    cov = _coefficient_covariance(fit.fitted, fit.fitted_values, fit.coef)
    s = np.zeros(6)
    resolved = 0
    for i in range(1, directions + 1):
        v = V[:, -i]
        if w[-i] >= 0:
            continue
        t, se = _top_along(fit.coef, cov, v)
        # the samples' half-width along v, were they uniform along it (their extreme
        # ones reach a box's corners, where the fit has the fewest samples)
        width = np.sqrt(3.0 * float(np.mean((fit.fitted @ v) ** 2)))
        if abs(t) + _TOP_SE * se <= width:
            s += t * v
            resolved += 1
    if not np.any(s):
        return RidgeScan(s, fit.origin_value, n0, resolved=resolved)
    value = float(np.asarray(chart.evaluate(f, s[None]), dtype=np.float64)[0])
    if not np.isfinite(value):
        return RidgeScan(np.zeros(6), fit.origin_value, n0 + 1)
    return RidgeScan(s, value, n0 + 1, resolved=resolved)


# A fitted top is taken when it lies this many standard errors inside the samples' width.
_TOP_SE = 2.0


def _coefficient_covariance(S: F64, values: F64, coef: F64) -> F64:
    """(28, 28) least-squares covariance of the coefficients ``coef`` fitted to ``values``
    (M,) at ``S`` (M, 6): the residuals' variance (the statistic's bumps about the fit)
    times ``(XᵀX)⁻¹``."""
    X = _design(S)
    resid = values - X @ coef
    sigma2 = float(resid @ resid) / max(X.shape[0] - X.shape[1], 1)
    return np.asarray(sigma2 * np.linalg.pinv(X.T @ X), dtype=np.float64)


def _top_along(coef: F64, cov: F64, v: F64) -> tuple[float, float]:
    """The top ``t`` along the unit direction ``v`` (6,) through the origin of the quadratic
    with coefficients ``coef`` (28,), and its standard error from their covariance ``cov``.

    Along ``v`` the fit is ``c + a t + b t² / 2`` with ``a = g·v`` and ``b = vᵀHv``, both
    linear in the coefficients; the error propagates ``cov`` through ``t = -a / b``. Needs
    ``b < 0``.
    """
    da = np.zeros(coef.shape[0])
    da[1:7] = v
    db = np.zeros(coef.shape[0])
    db[7:] = 2.0 * v[_IU[0]] * v[_IU[1]]  # q_ij s_i s_j along v: vᵀHv = 2 sum q_ij v_i v_j
    a, b = float(da @ coef), float(db @ coef)
    t = -a / b
    J = -(da + t * db) / b
    return t, float(np.sqrt(max(float(J @ cov @ J), 0.0)))


@dataclass(frozen=True)
class QuadraticFit:
    """The samples about a chart's origin and the quadratic fitted to them: the origin's
    value, the samples' (M_i, 6) coordinates and (M_i,) values per batch, the fit's (28,)
    coefficients (:func:`_design`'s columns; ``None`` when it failed), the (M, 6) finite
    samples it was fitted to and their (M,) values, and the evaluations taken."""

    origin_value: float
    points: list[F64]
    values: list[F64]
    coef: F64 | None
    fitted: F64
    fitted_values: F64
    evaluations: int


def _fit_about(
    f: BatchObjective, chart: PoseChart, rng: np.random.Generator, radius: float,
    samples: int, half_width: float, refine: bool,
) -> QuadraticFit:
    """``samples`` points from the box ``±radius`` about the chart's origin (one batch with
    the origin), a quadratic fitted to them; with ``refine`` a second batch in a box along
    that fit's eigenvectors (``_refined_radii``) and the quadratic fitted to it instead."""
    S = rng.uniform(-radius, radius, (samples, 6))
    v = np.asarray(chart.evaluate(f, np.vstack([np.zeros((1, 6)), S])), dtype=np.float64)
    points, values = [S], [v[1:]]
    try:
        coef = _coefficients(S, v[1:])
    except ValueError:
        return QuadraticFit(float(v[0]), points, values, None, S, v[1:], samples + 1)
    ok = np.isfinite(v[1:])
    fitted, fitted_values = S[ok], v[1:][ok]
    if refine:
        w, V = np.linalg.eigh(_gradient_hessian(coef)[1])
        r = _refined_radii(w, radius, half_width)
        S2 = (rng.uniform(-1.0, 1.0, (samples, 6)) * r) @ V.T
        v2 = np.asarray(chart.evaluate(f, S2), dtype=np.float64)
        points.append(S2)
        values.append(v2)
        try:
            coef = _coefficients(S2, v2)
            ok = np.isfinite(v2)
            fitted, fitted_values = S2[ok], v2[ok]
        except ValueError:
            pass  # the first fit stands
    return QuadraticFit(float(v[0]), points, values, coef, fitted, fitted_values,
                1 + sum(p.shape[0] for p in points))


def _refined_radii(w: F64, radius: float, half_width: float) -> F64:
    """Half-widths (6,) along the fitted eigenvectors for a second fit: 0.2 ``radius``
    along the steepest, wider as the curvature falls (equal drops of a quadratic), at most
    ``half_width``."""
    steep = max(float(-w.min()), 1e-300)
    return np.minimum(0.2 * radius * np.sqrt(steep / np.maximum(-w, steep * 1e-6)), half_width)
