"""The local contrast of a lidar's reflectivity, on the sweep's own grid or an angular one.

The lidar-side twin of :func:`camlidar.costs.scan_image_cost.local_contrast`: the
targetless statistics compare the image's local contrast with the reflectivity's, so that
neither side carries a smooth trend the other lacks (see :func:`reflectivity_contrast`).

A spinning lidar's sweep in firing order (or with ring indices) has its own grid, laser
lines × azimuth steps. A cloud that is not one — exported after voxel filtering or merging,
sorted by range, from a solid-state or non-repetitive scanner, or without ring indices and
stored in another order — gets the same contrast on a regular elevation × azimuth grid
instead (:func:`~camlidar.costs.laser_lines.contrast_grid` decides and says why; the
targetless methods put the choice into their diagnostics).
"""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from camlidar.costs.laser_lines import (
    ANGULAR_GRID,
    MAX_LINES,
    RING_LINES,
    SWEEP_LINES,
    ContrastGrid,
    contrast_grid,
    elevation,
    grid_summary,
    line_structure,
    sweep_lines,
)
from camlidar.errors import InputFormatError

__all__ = [
    "ANGULAR_GRID",
    "RING_LINES",
    "SWEEP_LINES",
    "ContrastGrid",
    "contrast_grid",
    "grid_summary",
    "reflectivity_contrast",
    "reflectivity_contrast_and_grid",
]

F64 = NDArray[np.float64]

# Relative floor of the local spread (the image side's 0.02 on grey levels in [0, 1]).
_CONTRAST_FLOOR = 0.02
# Angular-grid cell, as a fraction of the neighbourhood scale sigma_rad. Correlation with
# the sweep grid's contrast on the sweeps of laser_lines' measurement (KITTI; simulated
# garage and street): cells of sigma/2 0.964-0.988, sigma/3 0.970-0.993, sigma/4
# 0.972-0.993 at 1.8x the time.
_CELL_PER_SIGMA = 1.0 / 3.0
# Cap on the angular grid's cells (float32 arrays of this size, a few of them at once).
_MAX_CELLS = 4_000_000


def reflectivity_contrast(
    xyz: F64,
    intensity: F64,
    ring: NDArray[np.int64] | None,
    sigma_rad: float,
    grid: str | None = None,
) -> F64:
    """(N,) reflectivity of one sweep -> its local contrast in [0, 1] (NaN stays NaN).

    The lidar-side twin of :func:`camlidar.costs.scan_image_cost.local_contrast`, on the
    sweep's own grid: rows are the laser lines (``ring``, else :func:`sweep_lines` of the
    storage order) sorted by elevation, columns the azimuth at the sweep's median azimuth
    step. With ``m`` and ``s`` the Gaussian-weighted mean and spread of the neighbouring
    returns (``sigma_rad`` in elevation and azimuth; cells without a return carry no
    weight; azimuth wraps around), ``c = (r - m) / (s + 0.02 * spread)``, then the 1st..99th
    percentiles are stretched onto [0, 1]; ``spread`` is the 0.5..99.5 percentile range of
    the sweep's reflectivity, so the result does not depend on the sensor's intensity unit.
    Why: a return's intensity is albedo times the cosine of its incidence angle, a factor
    that drifts smoothly with range and surface orientation (on the ground it falls with
    range as ``height / range``) and which the image's local contrast has removed from the
    grey level; dividing by the local spread cancels it where it is locally constant.

    A cloud without such lines (:func:`contrast_grid`: not a spinning sweep in firing
    order) takes the same formula on a regular grid instead: elevation × azimuth cells of
    ``sigma_rad / 3`` (coarser only beyond 4·10⁶ cells), the returns of a cell averaged.
    :func:`reflectivity_contrast_and_grid` also returns which grid was used.

    Args:
        xyz: (N, 3) points in the lidar frame.
        intensity: (N,) reflectivity in any unit.
        ring: (N,) laser index of each point, or None.
        sigma_rad: neighbourhood scale, radians (> 0).
        grid: None (choose by :func:`contrast_grid`), ``"angular grid"`` or ``"sweep
            lines"`` (the lines of ``ring`` or of the storage order) to force one.

    Raises:
        InputFormatError: ``ring`` names more than 512 lines (see :func:`contrast_grid`).
    """
    return reflectivity_contrast_and_grid(xyz, intensity, ring, sigma_rad, grid)[0]


def reflectivity_contrast_and_grid(
    xyz: F64,
    intensity: F64,
    ring: NDArray[np.int64] | None,
    sigma_rad: float,
    grid: str | None = None,
) -> tuple[F64, ContrastGrid]:
    """:func:`reflectivity_contrast` (N,) and the :class:`ContrastGrid` it used.

    The grid is chosen on the returns with finite coordinates and reflectivity.
    """
    if grid not in (None, ANGULAR_GRID, SWEEP_LINES, RING_LINES):
        raise InputFormatError(
            f"reflectivity_contrast: grid {grid!r}: expected None, {ANGULAR_GRID!r} or "
            f"{SWEEP_LINES!r}"
        )
    r = np.asarray(intensity, dtype=np.float64)
    out = np.full(r.shape, np.nan)
    ok = np.isfinite(r) & np.all(np.isfinite(xyz), axis=1)
    if int(ok.sum()) < 2:
        return np.where(ok, 0.0, np.nan), ContrastGrid(
            RING_LINES if ring is not None else SWEEP_LINES)
    P, v = np.asarray(xyz, dtype=np.float64)[ok], r[ok]
    el = elevation(P)
    rg = np.asarray(ring, dtype=np.int64)[ok] if ring is not None else None
    if grid is None:
        chosen, line = line_structure(P, rg, el)
    elif grid == ANGULAR_GRID:
        chosen, line = ContrastGrid(ANGULAR_GRID, "asked for"), np.zeros(0, np.int64)
    else:
        line = rg if rg is not None else sweep_lines(P)
        chosen = ContrastGrid(RING_LINES if rg is not None else SWEEP_LINES)
    if chosen.kind == ANGULAR_GRID:
        row, col, n_rows, n_az, s_row, s_col = _angular_cells(P, el, sigma_rad)
    else:
        row, col, n_rows, n_az, s_row, s_col = _sweep_cells(P, line, el, sigma_rad)
    cell = row * n_az + col
    cnt = np.bincount(cell, minlength=n_rows * n_az).astype(np.float32)
    tot = np.bincount(cell, v, minlength=n_rows * n_az).astype(np.float32)
    occ = (cnt > 0).astype(np.float32).reshape(n_rows, n_az)
    val = (tot / np.maximum(cnt, 1.0)).reshape(n_rows, n_az)
    pad = min(math.ceil(4.0 * s_col), n_az)

    def blur(a: NDArray[Any]) -> NDArray[np.float32]:
        w = np.pad(np.asarray(a, dtype=np.float32), ((0, 0), (pad, pad)), mode="wrap")  # wraps
        b = cv2.GaussianBlur(w, (0, 0), sigmaX=s_col, sigmaY=s_row,
                             borderType=cv2.BORDER_REFLECT)
        return np.asarray(b[:, pad:pad + n_az], dtype=np.float32)

    weight = np.maximum(blur(occ), np.float32(1e-6))
    mean = blur(val * occ) / weight
    dev = np.where(occ > 0, val - mean, 0.0).astype(np.float32)
    sd = np.sqrt(np.maximum(blur(dev * dev) / weight, 0.0))
    lo_r, hi_r = (float(x) for x in np.percentile(v, [0.5, 99.5]))
    floor = _CONTRAST_FLOOR * (hi_r - lo_r)
    if not floor > 0:  # constant reflectivity: nothing to stretch
        out[ok] = 0.0
        return out, chosen
    c = (v - mean.reshape(-1)[cell]) / (sd.reshape(-1)[cell] + floor)
    lo, hi = (float(x) for x in np.percentile(c, [1.0, 99.0]))
    out[ok] = np.clip((c - lo) / (hi - lo), 0.0, 1.0) if hi - lo > 1e-9 else 0.0
    return out, chosen


_Cells = tuple[NDArray[np.int64], NDArray[np.int64], int, int, float, float]


def _sweep_cells(P: F64, line: NDArray[np.int64], el: F64, sigma_rad: float) -> _Cells:
    """Row (laser line by elevation) and column (azimuth step) of each of the (M, 3) points
    ``P`` (elevations ``el``), the grid's size and the blur's sigmas in rows and columns."""
    ids, row = np.unique(line, return_inverse=True)
    el_line = np.bincount(row, el) / np.bincount(row)
    row = np.argsort(np.argsort(el_line))[row]  # rows in elevation order
    az = np.arctan2(P[:, 1], P[:, 0])
    order = np.lexsort((az, row))
    d_az = np.diff(az[order])
    same = (row[order][1:] == row[order][:-1]) & (d_az > 1e-9)
    step = float(np.median(d_az[same])) if np.any(same) else 2.0 * math.pi / 360.0
    n_az = int(np.clip(round(2.0 * math.pi / step), 8, 20000))
    el_sorted = np.sort(el_line)
    el_step = float(np.median(np.diff(el_sorted))) if ids.size > 1 else step
    col = np.floor((az + math.pi) / (2.0 * math.pi) * n_az).astype(np.int64) % n_az
    n_rows = int(ids.size)
    if n_rows > MAX_LINES:  # only a caller's grid choice that skipped contrast_grid
        raise InputFormatError(
            f"reflectivity_contrast: a sweep of {n_rows} laser lines is not a spinning-lidar "
            "scan in firing order; give the clouds ring indices or set "
            "reflectivity_contrast=false"
        )
    s_col = max(sigma_rad / (2.0 * math.pi / n_az), 0.5)
    s_row = max(sigma_rad / max(el_step, 1e-6), 0.5)
    return row, col, n_rows, n_az, s_row, s_col


def _angular_cells(P: F64, el: F64, sigma_rad: float) -> _Cells:
    """Row (elevation) and column (azimuth) of each of the (M, 3) points ``P`` on a regular
    grid of ``sigma_rad / 3`` cells over the cloud's elevation range and the full circle of
    azimuth (coarser cells beyond ``_MAX_CELLS``), the grid's size and the blur's sigmas."""
    az = np.arctan2(P[:, 1], P[:, 0])
    el_lo = float(el.min())
    el_span = float(el.max()) - el_lo
    cell_rad = sigma_rad * _CELL_PER_SIGMA
    # the cell at which (el_span / cell + 1) * (2 pi / cell) = _MAX_CELLS
    tau = 2.0 * math.pi
    coarsest = (tau + math.sqrt(tau**2 + 4.0 * _MAX_CELLS * tau * el_span)) / (2.0 * _MAX_CELLS)
    cell_rad = max(cell_rad, coarsest)
    n_az = max(math.ceil(2.0 * math.pi / cell_rad), 8)
    n_rows = math.floor(el_span / cell_rad) + 1
    row = np.minimum(np.floor((el - el_lo) / cell_rad).astype(np.int64), n_rows - 1)
    col = np.floor((az + math.pi) / (2.0 * math.pi) * n_az).astype(np.int64) % n_az
    s_col = max(sigma_rad / (2.0 * math.pi / n_az), 0.5)
    s_row = max(sigma_rad / cell_rad, 0.5)
    return row, col, n_rows, n_az, s_row, s_col
