"""One timing parameter of the histogram statistics, found as the peak of its profile.

A clock offset (:mod:`~camlidar.methods.targetless_clock`) and a rolling shutter's readout
(:mod:`~camlidar.methods.targetless_readout`) each change where the points of a moving lidar
belong, so each has a profile ``x -> max over T of the statistic``. Its peak is found the
same way for both: a grid over the search range, each grid point's pose refined from its
neighbour's, outwards from a start; then a bounded scalar search between the best grid
point's neighbours. The uncertainty is the joint Fisher information of the pose and the
parameters (seed 002 eq. 12-14 with more parameters), whose 6 x 6 marginal then includes
what not knowing them costs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize_scalar

from camlidar.costs.scan_image_cost import HistogramCost
from camlidar.errors import CalibrationError, DegenerateConfigurationError
from camlidar.optim.crlb import block_inflation, information_inverse, score_table
from camlidar.optim.pose_search import PoseChart

__all__ = ["CostAt", "ProfileFit", "Refine", "check_sigma", "fit_profile", "joint_covariance"]

F64 = NDArray[np.float64]
# (cost at one value, start pose) -> (refined pose, its score, evaluations)
Refine = Callable[[HistogramCost, F64], tuple[F64, float, int]]
# (parameter value, the pose the value's pose search starts from) -> the cost at that value
CostAt = Callable[[float, F64], HistogramCost]


@dataclass(frozen=True)
class ProfileFit:
    """The profile's peak.

    Attributes:
        value_s: the parameter there, seconds.
        T: (4, 4) ``T_rig_lidar`` refined at that value.
        score: the statistic there.
        cost: the cost at that value.
        evaluations: cost evaluations spent.
        profile: (value s, statistic) of every value tried, in order.
    """

    value_s: float
    T: F64
    score: float
    cost: HistogramCost
    evaluations: int
    profile: list[tuple[float, float]] = field(default_factory=list)


def fit_profile(
    cost_at: CostAt,
    T: F64,
    grid: F64,
    start: int,
    refine: Refine,
    what: str,
    noun: str,
    bound_option: str,
    limits: tuple[float, float] | None = None,
    open_low: bool = False,
) -> ProfileFit:
    """Peak of the profile over the (n,) evenly spaced increasing ``grid`` (module docstring).

    ``T`` is the pose at ``grid[start]``, where the walk starts; every value's cost must share
    one smoothing bandwidth (its scores compare). While the best value is at an end of the
    grid, the grid grows there by its step, up to ``limits`` (the search's bounds; default
    the grid's ends). A peak at the upper limit, or at the lower one unless ``open_low`` (a
    lower bound that is the parameter's own, such as a readout of 0), raises
    CalibrationError naming ``bound_option``, as does a profile with no finite score;
    ``what`` starts the messages and ``noun`` names the parameter in them.
    """
    lo_limit, hi_limit = (float(grid[0]), float(grid[-1])) if limits is None else limits
    tried: dict[float, tuple[F64, float, HistogramCost]] = {}
    evals = 0

    def at(x: float, T_from: F64) -> float:
        nonlocal evals
        c = cost_at(x, T_from)
        Tk, v, n = refine(c, T_from)
        evals += n
        tried[x] = (Tk, v, c)
        return v

    def nearest_pose(x: float) -> F64:
        done = min(tried, key=lambda d: abs(d - x))
        return tried[done][0]

    points = [float(x) for x in grid]
    at(points[start], T)
    # outwards from the start on both sides, each from its neighbour's refined pose
    for i in [*range(start + 1, len(points)), *range(start - 1, -1, -1)]:
        at(points[i], nearest_pose(points[i]))
    step = float(grid[1] - grid[0])
    while True:
        values = np.array([tried[x][1] for x in points])
        if not np.any(np.isfinite(values)):
            raise CalibrationError(f"{what}: no value scores finitely")
        b = int(np.argmax(np.where(np.isfinite(values), values, -np.inf)))
        # a peak at an end of the grid that is not a limit: one more point beyond it
        if b == len(points) - 1 and points[-1] < hi_limit:
            points.append(min(points[-1] + step, hi_limit))
            at(points[-1], nearest_pose(points[-1]))
        elif b == 0 and points[0] > lo_limit:
            points.insert(0, max(points[0] - step, lo_limit))
            at(points[0], nearest_pose(points[0]))
        else:
            break
    if b == len(points) - 1 or (b == 0 and not open_low):
        raise CalibrationError(
            f"{what}: the statistic is highest at the search bound ({1000 * points[b]:+.0f} "
            f"ms); the {noun} may be larger: raise {bound_option}; or the pose it was "
            "profiled from is far off: start from a closer initial guess"
        )
    minimize_scalar(
        lambda d: -at(float(d), nearest_pose(float(d))),
        bounds=(points[max(b - 1, 0)], points[b + 1]),
        method="bounded",
        options={"xatol": 2e-4},
    )
    # the best of every value tried (the bounded search's own answer is one of them)
    best = max(tried, key=lambda d: tried[d][1])
    T_best, v_best, c_best = tried[best]
    profile = [(float(d), float(tried[d][1])) for d in tried]
    return ProfileFit(float(best), T_best, float(v_best), c_best, evals, profile)


def joint_covariance(
    at: HistogramCost,
    T: F64,
    shifted: Sequence[tuple[HistogramCost, HistogramCost, float]],
    block_px: float,
    singular_message: str,
) -> tuple[F64, F64, float, F64]:
    """The joint CRLB of the pose and k timing parameters at a fit.

    ``at`` is the cost at the fit; each of ``shifted`` is (the cost with one parameter
    ``+h``, with it ``-h``, ``h``) for its central difference. Returns (pose covariance
    (6, 6) = tau times the 6 x 6 marginal of the (6 + k) x (6 + k) inverse, that marginal,
    tau, the parameters' (k, k) marginal of the inverse (s^2; times tau for their
    covariance)).
    Raises DegenerateConfigurationError with ``singular_message`` when the joint information
    is singular.
    """
    p, score6, n = score_table(at.pdfs, PoseChart(T), h=1.0)
    mask = p > 0
    rows = [score6]
    for plus_cost, minus_cost, h in shifted:
        plus, _ = plus_cost.pdfs(T[None])
        minus, _ = minus_cost.pdfs(T[None])
        d = np.where(mask, (plus[0] - minus[0]) / (2 * h) / np.where(mask, p, 1.0), 0.0)
        rows.append(d[None])
    score = np.concatenate(rows)  # (6 + k, nx, ny) d log p
    k = score.shape[0]
    flat = score.reshape(k, -1)
    info = n * (flat * p.reshape(-1)[None]) @ flat.T
    info = 0.5 * (info + info.T)
    inv = information_inverse(info, singular_message)
    xb, yb, blocks = at.point_votes(T, block_px)
    tau = max(block_inflation(info, score[:, xb, yb].T, blocks, info_inverse=inv), 1.0)
    crlb6 = inv[:6, :6]
    return tau * crlb6, crlb6, tau, inv[6:, 6:]


def check_sigma(sigma_s: float, what: str, noun: str) -> None:
    """Raise DegenerateConfigurationError when a timing parameter's sigma exceeds a second
    (or is not finite): the frames do not observe it."""
    if not sigma_s <= 1.0:
        raise DegenerateConfigurationError(
            f"{what}: the {noun}'s sigma is {sigma_s:.2f} s: these frames do not observe it"
        )
