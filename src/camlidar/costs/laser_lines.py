"""The laser lines of a lidar cloud: from its ring indices, its storage order, or none.

A spinning lidar's sweep is a grid of laser lines × azimuth steps. The targetless costs use
its lines twice: the reflectivity's local contrast on that grid
(:mod:`camlidar.costs.reflectivity_contrast`) and the range discontinuities along and
across the lines (:func:`camlidar.costs.scan_image_cost.range_edge_weights`). A cloud that
is not such a sweep — exported after voxel filtering or merging, sorted by range, from a
solid-state or non-repetitive scanner, or without ring indices and stored in another
order — has no lines to use: :func:`contrast_grid` says so and why, and both costs then
work on angular neighbourhoods instead.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from camlidar.errors import InputFormatError

__all__ = [
    "ANGULAR_GRID",
    "MAX_LINES",
    "RING_LINES",
    "SWEEP_LINES",
    "ContrastGrid",
    "angular_order",
    "contrast_grid",
    "elevation",
    "grid_summary",
    "line_structure",
    "sweep_lines",
]

F64 = NDArray[np.float64]

# More sweep lines than any spinning lidar has: the cloud is not stored line after line.
MAX_LINES = 512
# A laser line is a band of elevation: the median distance of its points from the line's
# mean elevation stays about one line spacing or below. Measured on the storage order
# of KITTI HDL-64E sweeps (every frame of drives 0005 and 0048, two of the object split):
# 0.55-1.42 spacings (the most with near objects: the lasers sit apart on the head);
# simulated sweeps with ring indices 0. The lines the storage order gives a KITTI cloud
# shuffled, sorted by range or by x, or voxel-filtered in voxel order: 64 to 10^4
# spacings; a simulated sweep stored azimuth-major without its rings (two "lines"): > 100.
_MAX_LINE_SPREAD = 4.0
# One line has no spacing to compare with: at most 1 deg (KITTI's lines: 0.22-0.57 deg).
_MAX_SINGLE_LINE_SPREAD = math.radians(1.0)

SWEEP_LINES = "sweep lines"
RING_LINES = "ring lines"
ANGULAR_GRID = "angular grid"

# Elevation band of :func:`angular_order`: about a laser line's spacing on a 64-line head.
_ORDER_BAND_RAD = math.radians(0.4)


def sweep_lines(xyz: F64) -> NDArray[np.int64]:
    """(N,) sweep-line index of a cloud stored line after line (KITTI ``.bin`` order).

    A new line starts wherever the azimuth wraps around (jumps by more than 180°).
    """
    az = np.degrees(np.arctan2(xyz[:, 1], xyz[:, 0]))
    line = np.zeros(xyz.shape[0], dtype=np.int64)
    if xyz.shape[0] > 1:
        d = np.diff(az)
        wraps_down = int(np.sum(d < -180.0))
        wraps_up = int(np.sum(d > 180.0))
        line[1:] = np.cumsum(d < -180.0) if wraps_down >= wraps_up else np.cumsum(d > 180.0)
    return line


@dataclass(frozen=True)
class ContrastGrid:
    """How a cloud's points are laid out, and why: the grid that
    :func:`~camlidar.costs.reflectivity_contrast.reflectivity_contrast` uses for it, and
    whether :func:`~camlidar.costs.scan_image_cost.range_edge_weights` has lines to follow.

    Attributes:
        kind: ``"ring lines"`` (rows from the ring indices), ``"sweep lines"`` (rows from
            :func:`sweep_lines` of the storage order) or ``"angular grid"``.
        reason: a sentence for a person, set when the angular grid was chosen.
        line_spacing_rad: the lines' median spacing in elevation, radians, when the rows
            are laser lines (None otherwise, or when not measured).
    """

    kind: str
    reason: str = ""
    line_spacing_rad: float | None = None


def elevation(P: F64) -> F64:
    """(N,) elevation of (N, 3) points above the sensor's x-y plane, radians."""
    return np.arctan2(P[:, 2], np.hypot(P[:, 0], P[:, 1]))


def angular_order(xyz: F64) -> NDArray[np.int64]:
    """(N,) permutation putting a cloud in scan-like order: elevation bands of 0.4°, top
    down, each by azimuth (then elevation, then range, so only equal points tie).

    For a cloud without laser lines: it makes everything computed from it independent of
    how the points were stored, and keeps neighbouring points together in memory, as a
    sweep in firing order is (the cost kernels sample each point's pixels in storage order;
    random order costs them most of their cache hits).
    """
    P = np.asarray(xyz, dtype=np.float64)
    el = elevation(P)
    az = np.arctan2(P[:, 1], P[:, 0])
    r = np.linalg.norm(P, axis=1)
    band = np.floor(-el / _ORDER_BAND_RAD)
    return np.lexsort((r, el, az, band)).astype(np.int64)


def _line_check(line: NDArray[np.int64], el: F64) -> tuple[int, float, float]:
    """(number of lines, median |elevation - its line's mean|, median line spacing), rad."""
    lo, hi = int(line.min()), int(line.max())
    if hi - lo < 1 << 16:  # small indices (sweep lines, rings): count them without sorting
        row = line - lo
        cnt = np.bincount(row)
        used = cnt > 0
        m_all = np.bincount(row, el) / np.maximum(cnt, 1)
        m = m_all[used]
        dev = float(np.median(np.abs(el - m_all[row])))
    else:
        _, inv, cnt = np.unique(line, return_inverse=True, return_counts=True)
        m = np.bincount(inv, el) / cnt
        dev = float(np.median(np.abs(el - m[inv])))
    spacing = float(np.median(np.diff(np.sort(m)))) if m.size > 1 else float("nan")
    return int(m.size), dev, spacing


def _thin_lines(n: int, dev: float, spacing: float) -> bool:
    if n == 1:
        return dev <= _MAX_SINGLE_LINE_SPREAD
    return n <= MAX_LINES and dev <= _MAX_LINE_SPREAD * spacing


def contrast_grid(xyz: F64, ring: NDArray[np.int64] | None) -> ContrastGrid:
    """Whether a cloud has laser lines, and which (its :class:`ContrastGrid`, with the reason).

    Rows come from the laser lines when they are bands of elevation — at most 512 of them
    and the median distance of a point from its line's mean elevation at most four times
    the median spacing of the lines (one line: at most 1°): the ``ring`` indices when
    given, else the lines of the storage order (:func:`sweep_lines`, a new line at every
    azimuth wrap). Otherwise the cloud is not a spinning sweep in firing order and gets the
    angular grid.

    Args:
        xyz: (N, 3) points in the lidar frame (non-finite rows are ignored).
        ring: (N,) laser index of each point, or None.

    Raises:
        InputFormatError: ``ring`` holds more than 512 distinct values — no lidar has that
            many lasers, so the field is not a laser index.
    """
    P = np.asarray(xyz, dtype=np.float64)
    ok = np.all(np.isfinite(P), axis=1)
    if int(ok.sum()) < 2:
        return ContrastGrid(RING_LINES if ring is not None else SWEEP_LINES)
    rg = None if ring is None else np.asarray(ring, dtype=np.int64)[ok]
    return line_structure(P[ok], rg, elevation(P[ok]))[0]


def line_structure(
    P: F64, ring: NDArray[np.int64] | None, el: F64
) -> tuple[ContrastGrid, NDArray[np.int64]]:
    """:func:`contrast_grid` of finite points ``P`` (M, 3) with elevations ``el`` (M,),
    and the laser line of each point (``ring`` or the storage order's sweep lines)."""
    if ring is not None:
        n, dev, spacing = _line_check(ring, el)
        if n > MAX_LINES:
            raise InputFormatError(
                f"the cloud's ring indices name {n} laser lines, more than any spinning "
                f"lidar has ({MAX_LINES}): check the ring field, or drop it (the cloud is "
                "then taken as one without laser lines)"
            )
        if _thin_lines(n, dev, spacing):
            return ContrastGrid(RING_LINES, line_spacing_rad=_finite(spacing)), ring
        return ContrastGrid(ANGULAR_GRID, _spread_reason("ring indices", n, dev, spacing)), ring
    line = sweep_lines(P)
    n, dev, spacing = _line_check(line, el)
    if _thin_lines(n, dev, spacing):
        return ContrastGrid(SWEEP_LINES, line_spacing_rad=_finite(spacing)), line
    if n > MAX_LINES:
        return ContrastGrid(
            ANGULAR_GRID,
            f"no ring indices, and the storage order gives {n} sweep lines, more than a "
            f"spinning lidar has ({MAX_LINES}): not a sweep in firing order",
        ), line
    return ContrastGrid(ANGULAR_GRID, "no ring indices, and " + _spread_reason(
        "the storage order's sweep lines", n, dev, spacing)), line


def _finite(v: float) -> float | None:
    """``v``, or None when it is not finite (one line has no spacing)."""
    return float(v) if math.isfinite(v) else None


def _spread_reason(source: str, n: int, dev: float, spacing: float) -> str:
    thick = f"{math.degrees(dev):.2f} deg thick (median distance from the line's elevation)"
    if n == 1:
        return (f"{source} give one line {thick}, more than a laser line "
                f"({math.degrees(_MAX_SINGLE_LINE_SPREAD):.1f} deg)")
    return (f"{source} give {n} lines {thick}, more than {_MAX_LINE_SPREAD:g} times their "
            f"spacing ({math.degrees(spacing):.3f} deg): not laser lines")


def grid_summary(grids: Sequence[ContrastGrid]) -> str:
    """One line for a result's diagnostics: the grid of every cloud, and why if angular.

    ``"sweep lines"`` when every cloud took that grid; ``"angular grid: <reason>"``; mixed
    grids are counted, e.g. ``"angular grid on 2 of 10 clouds: <reason>; sweep lines on 8"``.
    """
    if not grids:
        return "none (no cloud with reflectivity)"
    kinds = [g.kind for g in grids]
    reason = next((g.reason for g in grids if g.kind == ANGULAR_GRID), "")
    if len(set(kinds)) == 1:
        return kinds[0] + (f": {reason}" if reason else "")
    parts = []
    for kind in (ANGULAR_GRID, RING_LINES, SWEEP_LINES):
        k = kinds.count(kind)
        if k:
            parts.append(f"{kind} on {k} of {len(kinds)} clouds"
                         + (f": {reason}" if kind == ANGULAR_GRID else ""))
    return "; ".join(parts)

