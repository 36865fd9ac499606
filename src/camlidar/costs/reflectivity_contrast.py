"""The local contrast of a spinning lidar's reflectivity, on the sweep's own grid.

The lidar-side twin of :func:`camlidar.costs.scan_image_cost.local_contrast`: the
targetless statistics compare the image's local contrast with the reflectivity's, so that
neither side carries a smooth trend the other lacks (see :func:`reflectivity_contrast`).
"""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from camlidar.costs.scan_image_cost import sweep_lines
from camlidar.errors import InputFormatError

__all__ = ["reflectivity_contrast"]

F64 = NDArray[np.float64]

# Relative floor of the local spread (the image side's 0.02 on grey levels in [0, 1]).
_CONTRAST_FLOOR = 0.02
# More sweep lines than any spinning lidar has: the cloud is not stored line after line.
_MAX_LINES = 512


def reflectivity_contrast(
    xyz: F64, intensity: F64, ring: NDArray[np.int64] | None, sigma_rad: float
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

    Args:
        xyz: (N, 3) points in the lidar frame.
        intensity: (N,) reflectivity in any unit.
        ring: (N,) laser index of each point, or None.
        sigma_rad: neighbourhood scale, radians (> 0).
    """
    r = np.asarray(intensity, dtype=np.float64)
    out = np.full(r.shape, np.nan)
    ok = np.isfinite(r) & np.all(np.isfinite(xyz), axis=1)
    if int(ok.sum()) < 2:
        return np.where(ok, 0.0, np.nan)
    P, v = np.asarray(xyz, dtype=np.float64)[ok], r[ok]
    line = np.asarray(ring, dtype=np.int64)[ok] if ring is not None else sweep_lines(P)
    ids, row = np.unique(line, return_inverse=True)
    el = np.arctan2(P[:, 2], np.hypot(P[:, 0], P[:, 1]))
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
    if n_rows > _MAX_LINES:
        raise InputFormatError(
            f"reflectivity_contrast: a sweep of {n_rows} laser lines is not a spinning-lidar "
            "scan in firing order; give the clouds ring indices or set "
            "reflectivity_contrast=false"
        )
    cell = row * n_az + col
    cnt = np.bincount(cell, minlength=n_rows * n_az).astype(np.float32)
    tot = np.bincount(cell, v, minlength=n_rows * n_az).astype(np.float32)
    occ = (cnt > 0).astype(np.float32).reshape(n_rows, n_az)
    val = (tot / np.maximum(cnt, 1.0)).reshape(n_rows, n_az)
    s_col = max(sigma_rad / (2.0 * math.pi / n_az), 0.5)
    s_row = max(sigma_rad / max(el_step, 1e-6), 0.5)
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
        return out
    c = (v - mean.reshape(-1)[cell]) / (sd.reshape(-1)[cell] + floor)
    lo, hi = (float(x) for x in np.percentile(c, [1.0, 99.0]))
    out[ok] = np.clip((c - lo) / (hi - lo), 0.0, 1.0) if hi - lo > 1e-9 else 0.0
    return out
