"""Camera–lidar clock offset of the histogram statistics (option ``estimate_clock_offset``).

On a moving vehicle an image stamped ``s`` by a camera whose clock runs ``offset`` behind the
lidar's was taken at lidar time ``s + offset``, from a pose the lidar reached later: pair k's
points, deskewed to the stamp, belong ``se3_exp(-offset * twist_k)`` further into the lidar
frame of then (:meth:`~camlidar.costs.scan_image_cost.PreparedPairs.with_clock_offset`).
Where every frame moves alike that is one fixed transform, which the extrinsic absorbs: only
frames at different speeds or turn rates tell the offset from the mount, and the spread of
the lidar's velocities over the frames is checked first.

The estimate is the peak of the profile ``offset -> max over T of the statistic``
(:func:`~camlidar.methods.targetless_profile.fit_profile`): a grid of offsets over
``[-bound, +bound]``, each with ``T`` refined from its neighbour's, then a bounded scalar
search between the best grid point's neighbours. Its uncertainty comes from
the joint 7 x 7 Fisher information of (pose, offset) at the peak (seed 002 eq. 12-14 with
one more parameter), so the pose's covariance is the 6 x 6 marginal and includes what not
knowing the offset costs.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from camlidar.costs.scan_image_cost import HistogramCost, PreparedPairs
from camlidar.data.scan_image import MOTION_SOURCES
from camlidar.errors import DegenerateConfigurationError, InputFormatError
from camlidar.methods.targetless_profile import (
    ProfileFit,
    Refine,
    check_sigma,
    fit_profile,
    joint_covariance,
)

__all__ = [
    "H_OFFSET",
    "check_motion_spread",
    "clock_offset_covariance",
    "fit_clock_offset",
]

F64 = NDArray[np.float64]

# Below these spreads of the lidar's velocity over the frames a 50 ms offset moves one
# frame against another by under 1 cm and 0.025 deg: nothing a 10-frame street resolves.
MIN_SPEED_SPREAD = 0.2  # m/s
MIN_TURN_SPREAD = float(np.radians(0.5))  # rad/s
# grid points over [-bound, +bound] (odd: offset 0 is one)
_GRID = 9
# seconds: the offset's central-difference step in the Fisher information (about 1 cm at
# 5 m/s, the pose's 1-unit step)
H_OFFSET = 0.002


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
    cost: HistogramCost, T: F64, bound_s: float, refine: Refine, beyond_s: float = 0.0
) -> ProfileFit:
    """Peak of the offset profile over ``[-bound_s, bound_s]`` (module docstring), from
    offset 0 where ``T`` was found; the grid grows above ``bound_s`` by up to ``beyond_s``
    while its top is best (a rolling shutter's mean row delay, which the offset takes while
    the readout is taken as 0).

    ``cost`` must have been evaluated once (its smoothing bandwidth fixed, shared by every
    offset so that their scores compare); ``refine`` maximises one offset's cost over the
    pose from a start. Raises CalibrationError when the peak is at the bound (the offset
    may lie beyond it) or no offset scores finitely.
    """
    if not (np.isfinite(bound_s) and 0.0 < bound_s <= 1.0):
        raise InputFormatError(
            f"option clock_offset_bound_s: expected 0 < bound <= 1 s, got {bound_s!r}")
    return fit_profile(lambda d, _T: cost.with_clock_offset(d), T,
                       np.linspace(-bound_s, bound_s, _GRID), _GRID // 2, refine,
                       "estimate_clock_offset", "offset", "clock_offset_bound_s",
                       limits=(-bound_s, bound_s + beyond_s))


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
    cov, crlb6, tau, timing = joint_covariance(
        cost.with_clock_offset(offset_s), T,
        [(cost.with_clock_offset(offset_s + H_OFFSET),
          cost.with_clock_offset(offset_s - H_OFFSET), H_OFFSET)],
        block_px,
        "estimate_clock_offset: the joint information of pose and clock offset is "
        "singular: these frames do not tell the offset from the extrinsic")
    sigma0 = float(np.sqrt(timing[0, 0]))
    sigma = float(np.sqrt(tau) * sigma0)
    check_sigma(sigma, "estimate_clock_offset", "offset")
    return cov, crlb6, tau, sigma, sigma0
