"""Camera–lidar clock offset of the histogram statistics (option ``estimate_clock_offset``).

On a moving vehicle an image stamped ``s`` by a camera whose clock runs ``offset`` behind the
lidar's was taken at lidar time ``s + offset``, from a pose the lidar reached later: pair k's
points, deskewed to the stamp, belong ``se3_exp(-offset * twist_k)`` further into the lidar
frame of then (:meth:`~camlidar.costs.scan_image_cost.PreparedPairs.with_clock_offset`).
Where every frame moves alike that is one fixed transform, which the extrinsic absorbs: only
frames at different speeds or turn rates tell the offset from the mount, and the spread of
the lidar's velocities over the frames is checked first.

The estimate is the peak of the profile ``offset -> max over T of the statistic``: a grid of
offsets over ``[-bound, +bound]``, each with ``T`` refined from its neighbour's, then a
bounded scalar search between the best grid point's neighbours. Its uncertainty comes from
the joint 7 x 7 Fisher information of (pose, offset) at the peak (seed 002 eq. 12-14 with
one more parameter), so the pose's covariance is the 6 x 6 marginal and includes what not
knowing the offset costs.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize_scalar

from camlidar.costs.scan_image_cost import HistogramCost, PreparedPairs
from camlidar.data.scan_image import MOTION_SOURCES
from camlidar.errors import CalibrationError, DegenerateConfigurationError, InputFormatError
from camlidar.optim.crlb import block_inflation, information_inverse, score_table
from camlidar.optim.pose_search import PoseChart

__all__ = [
    "ClockOffsetFit",
    "check_motion_spread",
    "clock_offset_covariance",
    "fit_clock_offset",
]

F64 = NDArray[np.float64]
# (cost at one offset, start pose) -> (refined pose, its score, evaluations)
Refine = Callable[[HistogramCost, F64], tuple[F64, float, int]]

# Below these spreads of the lidar's velocity over the frames a 50 ms offset moves one
# frame against another by under 1 cm and 0.025 deg: nothing a 10-frame street resolves.
MIN_SPEED_SPREAD = 0.2  # m/s
MIN_TURN_SPREAD = float(np.radians(0.5))  # rad/s
# grid points over [-bound, +bound] (odd: offset 0 is one)
_GRID = 9
# seconds: the offset's central-difference step in the Fisher information (about 1 cm at
# 5 m/s, the pose's 1-unit step)
_H_OFFSET = 0.002


@dataclass(frozen=True)
class ClockOffsetFit:
    """The profile's peak.

    Attributes:
        offset_s: the clock offset, seconds (camera stamp + offset = lidar time of the image).
        T: (4, 4) ``T_rig_lidar`` refined at that offset.
        value: the statistic there.
        cost: the cost at that offset (:meth:`HistogramCost.with_clock_offset`).
        evaluations: cost evaluations spent.
        profile: (offset s, statistic) of every offset tried, in order.
    """

    offset_s: float
    T: F64
    value: float
    cost: HistogramCost
    evaluations: int
    profile: list[tuple[float, float]] = field(default_factory=list)


def check_motion_spread(pairs: PreparedPairs) -> tuple[float, float]:
    """(speed spread m/s, turn-rate spread rad/s) over the pairs: the largest distance of a
    pair's linear / angular velocity from their mean.

    Raises InputFormatError when the pairs carry no twists, DegenerateConfigurationError
    when both spreads are below :data:`MIN_SPEED_SPREAD` / :data:`MIN_TURN_SPREAD`.
    """
    if pairs.twist is None:
        raise InputFormatError(
            "estimate_clock_offset: the data do not carry the lidar's motion at each image; "
            + MOTION_SOURCES
        )
    dev = pairs.twist - pairs.twist.mean(axis=0)
    dv = float(np.linalg.norm(dev[:, :3], axis=1).max())
    dw = float(np.linalg.norm(dev[:, 3:], axis=1).max())
    if dv < MIN_SPEED_SPREAD and dw < MIN_TURN_SPREAD:
        raise DegenerateConfigurationError(
            "estimate_clock_offset: the lidar moves alike at every image (speeds within "
            f"{dv:.2f} m/s, turn rates within {np.degrees(dw):.2f} deg/s of their mean), so a "
            "clock offset only shifts the extrinsic and cannot be told from it; use frames "
            f"at speeds at least {MIN_SPEED_SPREAD} m/s apart, or turning and not"
        )
    return dv, dw


def fit_clock_offset(
    cost: HistogramCost, T: F64, bound_s: float, refine: Refine
) -> ClockOffsetFit:
    """Peak of the offset profile over ``[-bound_s, bound_s]`` (module docstring).

    ``cost`` must have been evaluated once (its smoothing bandwidth fixed, shared by every
    offset so that their scores compare); ``refine`` maximises one offset's cost over the
    pose from a start. Raises CalibrationError when the peak is at the bound (the offset
    may lie beyond it) or no offset scores finitely.
    """
    if not (np.isfinite(bound_s) and 0.0 < bound_s <= 1.0):
        raise InputFormatError(
            f"option clock_offset_bound_s: expected 0 < bound <= 1 s, got {bound_s!r}")
    tried: dict[float, tuple[F64, float]] = {}
    evals = 0

    def at(offset: float, T_from: F64) -> float:
        nonlocal evals
        Tk, v, n = refine(cost.with_clock_offset(offset), T_from)
        evals += n
        tried[offset] = (Tk, v)
        return v

    def nearest_pose(offset: float) -> F64:
        done = min(tried, key=lambda d: abs(d - offset))
        return tried[done][0]

    grid = np.linspace(-bound_s, bound_s, _GRID)
    mid = _GRID // 2
    at(float(grid[mid]), T)
    # outwards from offset 0 on both sides, each start the neighbour's refined pose
    for i in [*range(mid + 1, _GRID), *range(mid - 1, -1, -1)]:
        at(float(grid[i]), nearest_pose(float(grid[i])))
    values = np.array([tried[float(d)][1] for d in grid])
    if not np.any(np.isfinite(values)):
        raise CalibrationError("estimate_clock_offset: no offset scores finitely")
    b = int(np.argmax(np.where(np.isfinite(values), values, -np.inf)))
    if b in (0, _GRID - 1):
        raise CalibrationError(
            f"estimate_clock_offset: the statistic is highest at the search bound "
            f"({1000 * grid[b]:+.0f} ms); the offset may be larger: raise "
            "clock_offset_bound_s"
        )
    step = float(grid[1] - grid[0])
    minimize_scalar(
        lambda d: -at(float(d), nearest_pose(float(d))),
        bounds=(float(grid[b]) - step, float(grid[b]) + step),
        method="bounded",
        options={"xatol": 2e-4},
    )
    # the best of every offset tried (the bounded search's own answer is one of them)
    best = max(tried, key=lambda d: tried[d][1])
    T_best, v_best = tried[best]
    profile = [(float(d), float(tried[d][1])) for d in tried]
    return ClockOffsetFit(float(best), T_best, float(v_best), cost.with_clock_offset(best),
                          evals, profile)


def clock_offset_covariance(
    cost: HistogramCost, T: F64, offset_s: float, block_px: float
) -> tuple[F64, F64, float, float, float]:
    """The joint CRLB of (pose, offset) at a fit.

    ``cost`` is the cost at offset 0 with the fit's bandwidth (the offset is applied here).
    Returns (pose covariance (6, 6) = tau times the 6 x 6 marginal of the 7 x 7 inverse,
    that marginal, tau, the offset's sigma in seconds (times sqrt(tau)), its correlation-free
    CRLB sigma). Raises DegenerateConfigurationError when the joint information is singular
    or the offset's sigma exceeds a second.
    """
    at = cost.with_clock_offset(offset_s)
    p, score6, n = score_table(at.pdfs, PoseChart(T), h=1.0)
    plus, _ = cost.with_clock_offset(offset_s + _H_OFFSET).pdfs(T[None])
    minus, _ = cost.with_clock_offset(offset_s - _H_OFFSET).pdfs(T[None])
    mask = p > 0
    d_off = np.where(mask, (plus[0] - minus[0]) / (2 * _H_OFFSET) / np.where(mask, p, 1.0), 0.0)
    score = np.concatenate([score6, d_off[None]])  # (7, nx, ny) d log p
    flat = score.reshape(7, -1)
    info = n * (flat * p.reshape(-1)[None]) @ flat.T
    info = 0.5 * (info + info.T)
    inv = information_inverse(
        info, "estimate_clock_offset: the joint information of pose and clock offset is "
        "singular: these frames do not tell the offset from the extrinsic")
    xb, yb, blocks = at.point_votes(T, block_px)
    tau = max(block_inflation(info, score[:, xb, yb].T, blocks, info_inverse=inv), 1.0)
    sigma0 = float(np.sqrt(inv[6, 6]))
    sigma = float(np.sqrt(tau) * sigma0)
    if not sigma <= 1.0:
        raise DegenerateConfigurationError(
            f"estimate_clock_offset: the offset's sigma is {sigma:.2f} s: these frames do not "
            "observe it"
        )
    crlb6 = inv[:6, :6]
    return tau * crlb6, crlb6, tau, sigma, sigma0
