"""Line scans along the flattest directions of a quadratic fitted around a pose.

A local search stops on any bump. On the flat ridge of a statistical cost (a camera's
translation down against its pitch, which leaves points at one depth in place) MI has bumps
about 10⁻⁴ high (on a value of about 0.2) a few millimetres apart, and compass steps of any
size stop on them, also along the Fisher information's axes, which need not follow the
ridge (the information sees only the cost's local gradients). A quadratic fitted by least
squares to the cost over a box a few steps wide sees through the bumps: its flattest
directions are the ridge, and a scan along them finds where the ridge is higher.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from camlidar.optim.pose_search import BatchObjective, PoseChart

__all__ = ["RidgeScan", "quadratic_fit", "ridge_scan"]

F64 = NDArray[np.float64]

_IU = np.triu_indices(6)


def _design(S: F64) -> F64:
    """(M, 28) columns of a full quadratic in the (M, 6) coordinates ``S``: 1, s_i, s_i s_j
    (i <= j)."""
    Q = S[:, :, None] * S[:, None, :]
    return np.hstack([np.ones((S.shape[0], 1)), S, Q[:, _IU[0], _IU[1]]])


def quadratic_fit(S: F64, values: F64) -> tuple[F64, F64]:
    """Least-squares quadratic through ``values`` (M,) at (M, 6) chart coordinates ``S``.

    Returns (gradient (6,), Hessian (6, 6)) at the chart's origin. Samples with non-finite
    values (outside the search bounds, too few votes) are left out; fewer than 28 finite
    ones raise ``ValueError``.
    """
    ok = np.isfinite(values)
    if int(np.count_nonzero(ok)) < 28:
        raise ValueError("quadratic_fit: fewer than 28 finite samples for 28 coefficients")
    coef, *_ = np.linalg.lstsq(_design(S[ok]), values[ok], rcond=None)
    H = np.zeros((6, 6))
    H[_IU] = coef[7:]
    # q_ij s_i s_j with i < j is H_ij s_i s_j / 2 counted twice; q_ii s_i² is H_ii s_i² / 2
    H = H + H.T
    return np.asarray(coef[1:7], dtype=np.float64), H


@dataclass(frozen=True)
class RidgeScan:
    """The best point of a ridge scan: chart coordinates ``s`` (6,), its ``value``, and the
    ``evaluations`` the scan took."""

    s: F64
    value: float
    evaluations: int


def ridge_scan(
    f: BatchObjective,
    chart: PoseChart,
    rng: np.random.Generator,
    radius: float = 1.5,
    samples: int = 120,
    half_width: float = 2.5,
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
    S = rng.uniform(-radius, radius, (samples, 6))
    v = np.asarray(chart.evaluate(f, np.vstack([np.zeros((1, 6)), S])), dtype=np.float64)
    v0 = float(v[0])
    try:
        _, H = quadratic_fit(S, v[1:])
    except ValueError:
        return RidgeScan(np.zeros(6), v0, samples + 1)
    # every point scored, the scan's lines first (a tie goes to them), then the fits' samples
    points, values = [S], [v[1:]]
    w, V = np.linalg.eigh(H)  # ascending: the flattest directions (least negative) last
    if refine:
        r = _refined_radii(w, radius, half_width)
        S2 = (rng.uniform(-1.0, 1.0, (samples, 6)) * r) @ V.T
        v2 = np.asarray(chart.evaluate(f, S2), dtype=np.float64)
        points.append(S2)
        values.append(v2)
        try:
            _, H = quadratic_fit(S2, v2)
            w, V = np.linalg.eigh(H)
        except ValueError:
            pass
    t = np.arange(-half_width, half_width + 0.5 * step, step)
    t = t[np.abs(t) > 0.5 * step]  # the origin is scored already
    line = np.vstack([t[:, None] * V[:, -1 - i][None] for i in range(directions)])
    points.insert(0, line)
    values.insert(0, np.asarray(chart.evaluate(f, line), dtype=np.float64))
    P, pv = np.vstack(points), np.concatenate(values)
    evals = 1 + P.shape[0]
    k = int(np.argmax(np.where(np.isfinite(pv), pv, -np.inf)))
    if pv[k] > v0:
        return RidgeScan(P[k], float(pv[k]), evals)
    return RidgeScan(np.zeros(6), v0, evals)


def _refined_radii(w: F64, radius: float, half_width: float) -> F64:
    """Half-widths (6,) along the fitted eigenvectors for a second fit: 0.2 ``radius``
    along the steepest, wider as the curvature falls (equal drops of a quadratic), at most
    ``half_width``."""
    steep = max(float(-w.min()), 1e-300)
    return np.minimum(0.2 * radius * np.sqrt(steep / np.maximum(-w, steep * 1e-6)), half_width)
