"""Rolling-shutter cameras on a moving lidar: each image row is exposed at its own time.

A rolling shutter reads its rows one after another: row ``v`` of an ``H``-row image is
exposed ``v * readout_s / H`` after the image's time (its stamp on the lidar's clock; the
first row's exposure). While the vehicle moves, a point that lands on row ``v`` is seen
from where the lidar is then, so it must be carried into the lidar frame of that instant:
``se3_exp(-delay * twist) @ p`` with the lidar's velocity ``twist = (v, omega)`` (lidar frame,
constant over the readout). Which row a point lands on depends on the extrinsic; callers
take the rows at their current estimate (a few pixels off change a delay by a few pixels'
worth of ``readout_s / H``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from camlidar.errors import InputFormatError
from camlidar.geometry import se3

__all__ = ["MAX_READOUT_S", "camera_rows", "move_by_twist", "points_at_row_times",
           "readout_option", "row_delays"]

F64 = NDArray[np.float64]

# Readout times of real rolling shutters are 5-60 ms; a value above this is a unit mistake.
MAX_READOUT_S = 0.2
# Points nearer the camera plane than this (m) have no row (the kernels' ZMIN).
_Z_MIN = 0.1
# Fixed-point passes of the row times (points_at_row_times). Each pass shrinks a row's
# error by the rows the point moves over one row's time: at 8 m/s, 4 m ahead, 40 ms over
# 375 rows about 0.02, so five passes leave < 1e-7 px of the first guess's ~8 px.
ROW_ITERATIONS = 5


def readout_option(value: object, name: str = "rolling_shutter_s") -> float:
    """A readout time in seconds from an option value: a number in ``0..MAX_READOUT_S``.

    Raises:
        InputFormatError: anything else (a boolean, text, NaN, negative, too large).
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputFormatError(f"option {name}: expected a readout time in seconds, got "
                               f"{value!r}")
    s = float(value)
    if not 0.0 <= s <= MAX_READOUT_S:
        raise InputFormatError(f"option {name}: expected 0 <= seconds <= {MAX_READOUT_S} "
                               "(a rolling shutter's readout: H rows times the line delay), "
                               f"got {value!r}")
    return s


def camera_rows(T_cam_lidar: ArrayLike, camera: Any, P: F64) -> F64:
    """(N, 3) lidar points -> (N,) rows of the image of ``camera`` (a model of
    :mod:`camlidar.geometry.camera`, distortion included: the sensor's own rows) under the
    (3, 4) or (4, 4) ``T_cam_lidar``; NaN for points not in front of the camera."""
    P_cam = se3.transform_points(np.asarray(T_cam_lidar, dtype=np.float64)[:3], P)
    front = P_cam[:, 2] > _Z_MIN
    if front.all():
        return np.asarray(camera.project(P_cam), dtype=np.float64)[:, 1]
    v = np.full(P.shape[0], np.nan)
    if front.any():
        v[front] = np.asarray(camera.project(P_cam[front]), dtype=np.float64)[:, 1]
    return v


def row_delays(v: ArrayLike, height: int, readout_s: float) -> F64:
    """(N,) image rows (pixel coordinates, any float; NaN allowed) -> (N,) exposure delays, s.

    ``clip(v, 0, H - 1) * readout_s / H``: a row's delay after the image's time (row 0's
    exposure). Rows outside the image take the nearest edge row's delay; NaN rows 0.
    """
    rows = np.clip(np.nan_to_num(np.asarray(v, dtype=np.float64), nan=0.0), 0.0, height - 1)
    return rows * (float(readout_s) / int(height))


def move_by_twist(P: ArrayLike, twist: ArrayLike, dt: ArrayLike) -> F64:
    """(N, 3) points of the lidar frame at time t -> the same points in its frame at t + dt.

    Each point ``i`` becomes ``se3_exp(-dt[i] * twist) @ p_i`` (exact for a constant
    velocity ``twist = (v, omega)``, m/s and rad/s in the lidar frame), vectorised over the
    points; ``dt`` is (N,) seconds or a scalar.
    """
    p = np.ascontiguousarray(P, dtype=np.float64)
    delays = np.ascontiguousarray(np.broadcast_to(np.asarray(dt, dtype=np.float64),
                                                  p.shape[:1]))
    return _moved(p, _twist(twist), delays)


def _twist(twist: ArrayLike) -> F64:
    """A twist ``(v, omega)`` as a (6,) float64 array."""
    return np.ascontiguousarray(twist, dtype=np.float64).reshape(6)


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _move_kernel(p: F64, dt: F64, xi: F64, out: F64) -> None:
    """out[i] = se3_exp(-dt[i] * xi) @ p[i] for (N, 3) ``p``, (N,) ``dt``, twist ``xi``.

    One pass over the points (numpy's version made some twenty (N,) temporaries a call). The
    rotation axis ``k`` is the twist's, so ``se3_exp`` is Rodrigues' formula about it with
    angle ``a = -dt * |omega|``: ``p + sin a (k x p) + (1 - cos a) k x (k x p)``, plus the
    translation ``V (-dt v)``, ``V = I + (1 - cos a)/a K + (a - sin a)/a K^2``.
    """
    v0, v1, v2 = xi[0], xi[1], xi[2]
    w0, w1, w2 = xi[3], xi[4], xi[5]
    speed = np.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    n = p.shape[0]
    if speed == 0.0:
        for i in range(n):
            out[i, 0] = p[i, 0] - dt[i] * v0
            out[i, 1] = p[i, 1] - dt[i] * v1
            out[i, 2] = p[i, 2] - dt[i] * v2
        return
    k0, k1, k2 = w0 / speed, w1 / speed, w2 / speed
    # k x v and k x (k x v): the same for every point
    kv0, kv1, kv2 = k1 * v2 - k2 * v1, k2 * v0 - k0 * v2, k0 * v1 - k1 * v0
    kkv0, kkv1, kkv2 = k1 * kv2 - k2 * kv1, k2 * kv0 - k0 * kv2, k0 * kv1 - k1 * kv0
    for i in range(n):
        x, y, z = p[i, 0], p[i, 1], p[i, 2]
        a = -dt[i] * speed
        s, c = np.sin(a), np.cos(a)
        a2 = a * a
        # the series below 1e-4 rad, where the closed form loses digits
        if abs(a) < 1e-4:
            c1 = a * (0.5 - a2 / 24.0)
            c2 = a2 * (1.0 / 6.0 - a2 / 120.0)
        else:
            c1 = (1.0 - c) / a
            c2 = (a - s) / a
        kp0, kp1, kp2 = k1 * z - k2 * y, k2 * x - k0 * z, k0 * y - k1 * x
        kkp0, kkp1, kkp2 = k1 * kp2 - k2 * kp1, k2 * kp0 - k0 * kp2, k0 * kp1 - k1 * kp0
        oc = 1.0 - c
        out[i, 0] = x + s * kp0 + oc * kkp0 - dt[i] * (v0 + c1 * kv0 + c2 * kkv0)
        out[i, 1] = y + s * kp1 + oc * kkp1 - dt[i] * (v1 + c1 * kv1 + c2 * kkv1)
        out[i, 2] = z + s * kp2 + oc * kkp2 - dt[i] * (v2 + c1 * kv2 + c2 * kkv2)


def _moved(p: F64, xi: F64, dt: F64) -> F64:
    """(N, 3) points, twist, (N,) delays -> (N, 3) ``se3_exp(-dt[i] * xi) @ p_i``."""
    out = np.empty_like(p)
    _move_kernel(p, dt, xi, out)
    return out


def points_at_row_times(
    P: ArrayLike,
    twist: ArrayLike,
    rows_of: Callable[[F64], F64],
    height: int,
    readout_s: float,
) -> F64:
    """(N, 3) lidar points at the image's time -> each at the time of the row it lands on.

    ``rows_of`` maps (N, 3) lidar points to their (N,) image rows (NaN where they do not
    project; the caller's extrinsic and camera). A moved point lands on another row, so
    the row times are iterated (:data:`ROW_ITERATIONS` passes), each point moved from its
    original position by :func:`move_by_twist` with its :func:`row_delays` delay.
    """
    p = np.ascontiguousarray(P, dtype=np.float64)
    xi = _twist(twist)
    out = p
    for _ in range(ROW_ITERATIONS):
        out = _moved(p, xi, row_delays(rows_of(out), height, readout_s))
    return out
