"""A rolling shutter's readout time, estimated with the pose (option ``estimate_rolling_shutter``).

With a readout ``R`` a point on row ``v`` of an ``H``-row image was seen ``v * R / H`` after
the image's time (:mod:`camlidar.data.rolling_shutter`). On a moving lidar that moves the
points of the lower rows against those of the upper ones, which no extrinsic absorbs, and
moves all of them by the mean delay, which an extrinsic absorbs where every frame moves
alike. The estimate is the peak of the profile ``R -> max over T of the statistic`` over
``[0, bound]`` (:func:`~camlidar.methods.targetless_profile.fit_profile`; a peak at 0 is a
global shutter's answer, not a bound's).

With a clock offset estimated too, the two share the mean delay: the offset ``o_0`` found at
``R = 0`` holds ``offset + pivot * R``, ``pivot`` about the points' mean row over ``H``. So
the readout's profile keeps that mean delay (each ``R`` with the offset ``o_0 - pivot * R``)
and asks only about the rows against each other; then the offset's profile is taken again
at the readout found. How much of a readout the offset takes is the slope of the ridge of
best offsets, which the points' mean row only approximates; the two offset fits give its
secant, along which the readout's profile is taken once more
(:func:`fit_readout_and_offset`). The uncertainty is the joint Fisher information of the
pose, the readout and (when estimated) the offset.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from camlidar.costs.scan_image_cost import HistogramCost, PreparedPairs
from camlidar.data.rolling_shutter import readout_option
from camlidar.errors import DegenerateConfigurationError, InputFormatError
from camlidar.methods.targetless_clock import H_OFFSET, MIN_SPEED_SPREAD, MIN_TURN_SPREAD
from camlidar.methods.targetless_profile import (
    CostAt,
    ProfileFit,
    Refine,
    check_sigma,
    fit_profile,
    joint_covariance,
)

__all__ = ["H_READOUT", "check_moving", "fit_readout", "fit_readout_and_offset",
           "readout_bound_option", "readout_covariance"]

F64 = NDArray[np.float64]

# grid points over [0, bound]
_GRID = 9
# seconds: the readout's central-difference step in the Fisher information (the points' mean
# delay moves by about half of it: 1 cm at 5 m/s, as the offset's step)
H_READOUT = 0.004
# the offset's profile at a readout found: +- this around where the line put it (s), on a
# grid of 5; it moves by the pivot's error times R, a few ms at most
_OFFSET_SPAN = 0.006
# the readout's second profile: +- this around the first's result (s), on a grid of 5
_READOUT_SPAN = 0.006
# below this first readout (s) the ridge's secant is not taken: its slope would rest on
# offsets a fraction of their sigma apart, and the pivot's error costs under 1 ms of offset
_MIN_SECANT = 0.005


def readout_bound_option(value: object) -> float:
    """The search bound (s) from option ``rolling_shutter_bound_s``: a readout time
    (:func:`~camlidar.data.rolling_shutter.readout_option`) above 0. Raises
    InputFormatError."""
    bound = readout_option(value, "rolling_shutter_bound_s")
    if bound == 0.0:
        raise InputFormatError("option rolling_shutter_bound_s: expected a bound above 0 s")
    return bound


def check_moving(pairs: PreparedPairs) -> None:
    """Raise DegenerateConfigurationError when the lidar hardly moves at any image: below
    :data:`~camlidar.methods.targetless_clock.MIN_SPEED_SPREAD` m/s and
    :data:`~camlidar.methods.targetless_clock.MIN_TURN_SPREAD` rad/s at every pair, where
    even a 0.1 s readout moves the points by about a centimetre at most, against the
    decimetres a 30 ms one moves them at street speeds. ``pairs`` must carry twists."""
    assert pairs.twist is not None
    speed = float(np.linalg.norm(pairs.twist[:, :3], axis=1).max())
    turn = float(np.linalg.norm(pairs.twist[:, 3:], axis=1).max())
    if speed < MIN_SPEED_SPREAD and turn < MIN_TURN_SPREAD:
        raise DegenerateConfigurationError(
            "estimate_rolling_shutter: the lidar hardly moves at any image (at most "
            f"{speed:.2f} m/s and {np.degrees(turn):.2f} deg/s), so every readout gives the same "
            f"points; use frames taken while moving (at least {MIN_SPEED_SPREAD} m/s or "
            f"{np.degrees(MIN_TURN_SPREAD):.1f} deg/s)"
        )


def fit_readout(cost: HistogramCost, T: F64, bound_s: float, refine: Refine) -> ProfileFit:
    """Peak of the readout profile over ``[0, bound_s]`` from ``R = 0``, where ``T`` was
    found, at the cost's own clock (no offset estimated). ``cost`` is the global-shutter cost
    with its bandwidth fixed (evaluated once); each readout's rows are taken at the pose its
    search starts from (its neighbour's). Raises CalibrationError when the peak is at
    ``bound_s``."""
    return _readout_profile(lambda R, T_from: cost.with_rolling_shutter(R, T_from), T,
                            np.linspace(0.0, bound_s, _GRID), 0, refine, bound_s)


def fit_readout_and_offset(
    cost: HistogramCost, T: F64, bound_s: float, refine: Refine, offset_s: float,
    pivot: float, offset_bound_s: float,
) -> tuple[ProfileFit, ProfileFit]:
    """The readout and the clock offset together, from the offset ``offset_s`` found at
    readout 0 with the pose ``T`` (module docstring). Returns (the last readout profile, the
    offset's profile at its readout).

    1. The readout's profile over ``[0, bound_s]`` along ``o(R) = offset_s - pivot * R``
       (``pivot``: the points' mean row over H), then the offset's at the readout found.
    2. The ridge of best offsets passes through both offset fits, at readout 0 and at the
       readout found; where the two are far enough apart for the secant to tell its slope,
       the readout's profile is taken again along it, near the first readout, and the
       offset's at the new readout. (On a simulated street the points' mean row, 0.68,
       missed the ridge's slope, 0.60: the first pass ended at 26.6 ms for 30.)
    Raises CalibrationError when a peak is at a bound (``bound_s``, or the offset's
    ``offset_bound_s``).
    """
    def along(o0: float, R0: float, slope: float) -> CostAt:
        return lambda R, T_from: cost.with_clock_offset(o0 - slope * (R - R0)
                                                        ).with_rolling_shutter(R, T_from)

    readout = _readout_profile(along(offset_s, 0.0, pivot), T,
                               np.linspace(0.0, bound_s, _GRID), 0, refine, bound_s)
    R1 = readout.value_s
    clock = _offset_at(cost, readout.T, R1, offset_s - pivot * R1, refine, offset_bound_s)
    if R1 < _MIN_SECANT:
        return readout, clock
    pivot = (offset_s - clock.value_s) / R1
    lo = max(R1 - _READOUT_SPAN, 0.0)
    grid = np.linspace(lo, min(lo + 2 * _READOUT_SPAN, bound_s), 5)
    readout = _readout_profile(along(clock.value_s, R1, pivot), clock.T, grid,
                               int(np.argmin(np.abs(grid - R1))), refine, bound_s)
    R2 = readout.value_s
    clock = _offset_at(cost, readout.T, R2, clock.value_s - pivot * (R2 - R1), refine,
                       offset_bound_s)
    return readout, clock


def _readout_profile(cost_at: CostAt, T: F64, grid: F64, start: int, refine: Refine,
                     bound_s: float) -> ProfileFit:
    """:func:`~camlidar.methods.targetless_profile.fit_profile` of a readout over ``grid``
    within ``[0, bound_s]``: 0 is the readout's own bound (open), ``bound_s`` the search's."""
    return fit_profile(cost_at, T, grid, start, refine, "estimate_rolling_shutter", "readout",
                       "rolling_shutter_bound_s", limits=(0.0, bound_s), open_low=True)


def _offset_at(cost: HistogramCost, T: F64, readout_s: float, offset_s: float,
               refine: Refine, bound_s: float) -> ProfileFit:
    """The clock offset's profile at a readout: a grid of five offsets over ``offset_s``
    +- 6 ms (grown while its end is best, within +-``bound_s``), then the bounded search;
    rows at each search's start."""
    grid = offset_s + np.linspace(-_OFFSET_SPAN, _OFFSET_SPAN, 5)
    return fit_profile(
        lambda d, T_from: cost.with_clock_offset(d).with_rolling_shutter(readout_s, T_from),
        T, grid, 2, refine, "estimate_clock_offset", "offset", "clock_offset_bound_s",
        limits=(-bound_s, bound_s))


def readout_covariance(
    cost: HistogramCost, T: F64, readout_s: float, offset_s: float | None, block_px: float
) -> tuple[F64, F64, float, F64, F64]:
    """The joint CRLB of (pose, readout) or, with ``offset_s``, (pose, offset, readout).

    ``cost`` is the global-shutter cost at offset 0 with the fit's bandwidth (the offset and
    the readout are applied here, the rows at ``T``). Returns (pose covariance (6, 6), the
    6 x 6 marginal, tau, sigmas (s; the offset's first when estimated, then the readout's),
    the sigmas without tau). Raises DegenerateConfigurationError when the joint information
    is singular or a sigma exceeds a second.
    """
    def at(d: float, R: float) -> HistogramCost:
        return (cost if offset_s is None else cost.with_clock_offset(d)).with_rolling_shutter(
            R, T)

    o = 0.0 if offset_s is None else offset_s
    shifted = []
    if offset_s is not None:
        shifted.append((at(o + H_OFFSET, readout_s), at(o - H_OFFSET, readout_s), H_OFFSET))
    shifted.append((at(o, readout_s + H_READOUT), at(o, readout_s - H_READOUT), H_READOUT))
    cov, crlb6, tau, timing = joint_covariance(
        at(o, readout_s), T, shifted, block_px,
        "estimate_rolling_shutter: the joint information of the pose and the readout is "
        "singular: these frames do not tell the readout from the extrinsic")
    sigma0 = np.sqrt(np.diag(timing))
    sigma = np.sqrt(tau) * sigma0
    for s, noun in zip(sigma, ["offset", "readout"][-len(shifted):], strict=True):
        check_sigma(float(s), "estimate_rolling_shutter", noun)
    return cov, crlb6, tau, sigma, sigma0
