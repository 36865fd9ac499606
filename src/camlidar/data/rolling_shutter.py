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

import numpy as np
from numpy.typing import ArrayLike, NDArray

from camlidar.errors import InputFormatError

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
    T = np.asarray(T_cam_lidar, dtype=np.float64)
    R, t = T[:3, :3], T[:3, 3]
    # written out: a skinny (N, 3) @ (3, 3) product is many times slower under a
    # multi-threaded BLAS
    x, y, z = (R[i, 0] * P[:, 0] + R[i, 1] * P[:, 1] + R[i, 2] * P[:, 2] + t[i]
               for i in range(3))
    front = z > _Z_MIN
    v = np.full(P.shape[0], np.nan)
    if front.any():
        Pc = np.column_stack([x[front], y[front], z[front]])
        v[front] = np.asarray(camera.project(Pc), dtype=np.float64)[:, 1]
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
    p = np.asarray(P, dtype=np.float64)
    return _TwistMotion(p, twist).moved(np.broadcast_to(np.asarray(dt, dtype=np.float64),
                                                        p.shape[:1]))


class _TwistMotion:
    """:func:`move_by_twist` of fixed points and twist for any delays: the rotation axis is
    the twist's, so the cross products are taken once and each delay only scales them."""

    def __init__(self, p: F64, twist: ArrayLike) -> None:
        xi = np.asarray(twist, dtype=np.float64).reshape(6)
        self.p, self.v = p, xi[:3]
        self.speed = float(np.linalg.norm(xi[3:]))
        if self.speed > 0.0:
            k = xi[3:] / self.speed
            self.kp = np.cross(k, p)
            self.kkp = np.cross(k, self.kp)
            self.kv = np.cross(k, self.v)
            self.kkv = np.cross(k, self.kv)

    def moved(self, dt: F64) -> F64:
        """(N,) delays -> (N, 3) points, ``se3_exp(-dt[i] * twist) @ p_i``."""
        if self.speed == 0.0:
            return self.p - dt[:, None] * self.v
        a = -dt * self.speed  # signed angle of each point's rotation about the axis
        s, c = np.sin(a), np.cos(a)
        # exp's translation V @ (-dt v), V = I + (1 - cos a)/a K + (a - sin a)/a K^2; its
        # series below 1e-4 rad, where the closed form loses digits
        small = np.abs(a) < 1e-4
        a_safe = np.where(small, 1.0, a)
        a2 = a * a  # not a**n: numpy's power of negative bases is ~30x slower
        c1 = np.where(small, a * (0.5 - a2 / 24.0), (1.0 - c) / a_safe)
        c2 = np.where(small, a2 * (1.0 / 6.0 - a2 / 120.0), (a - s) / a_safe)
        t = -dt[:, None] * (self.v + c1[:, None] * self.kv + c2[:, None] * self.kkv)
        return self.p + s[:, None] * self.kp + (1.0 - c)[:, None] * self.kkp + t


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
    p = np.asarray(P, dtype=np.float64)
    motion = _TwistMotion(p, twist)
    out = p
    for _ in range(ROW_ITERATIONS):
        out = motion.moved(row_delays(rows_of(out), height, readout_s))
    return out
