"""A spinning lidar's sweep under the vehicle's motion, and its undoing (deskewing).

A spinning lidar reports each point in its frame at the point's own firing time. While the
vehicle drives and turns, one revolution (0.1 s at 10 Hz) is therefore not a snapshot: a
turn at ``yaw_rate`` scales the sweep's azimuths by ``1 + yaw_rate * T / 2pi`` (clockwise
sweep), which a lidar-camera extrinsic mimics with a shift along the camera's optical axis
(4-6 cm in the turns of KITTI drive 0005; README, "Which frames").
"""

from __future__ import annotations

import numpy as np

from camlidar.data.sensors import PointCloud

__all__ = ["deskew_to_forward"]


def deskew_to_forward(
    cloud: PointCloud,
    speed: float,
    yaw_rate: float,
    revolution_s: float = 0.1,
    clockwise: bool = True,
) -> PointCloud:
    """Points as the lidar would have measured them all at once when it faced forward.

    ``cloud``: one revolution, (N, 3) points in the lidar frame (x forward, y left, z up), each
    at its firing time. Forward (azimuth 0) is fired at the instant the result refers to
    (KITTI triggers its cameras then); a ``clockwise`` sweep (seen from above, as the
    HDL-64E) fires a point of azimuth ``a = atan2(y, x)`` in (-pi, pi] ``a / 2pi *
    revolution_s`` before that instant, an anticlockwise one as long after it. With planar
    motion at ``speed`` (m/s) along lidar x and ``yaw_rate`` (rad/s, left positive) about z,
    a static point seen at time t sits at ``Rz(-w dt) (p - [v dt, 0, 0])`` at time t + dt
    (first order in the motion of one revolution). Returns a new cloud, other fields kept.
    """
    xyz = cloud.xyz
    # dt: from the point's firing to the forward instant
    dt = np.arctan2(xyz[:, 1], xyz[:, 0]) / (2.0 * np.pi) * revolution_s
    if not clockwise:
        dt = -dt
    x = xyz[:, 0] - speed * dt
    ang = -yaw_rate * dt
    c, s = np.cos(ang), np.sin(ang)
    out = np.column_stack([c * x - s * xyz[:, 1], s * x + c * xyz[:, 1], xyz[:, 2]])
    return PointCloud(out, cloud.intensity, cloud.ring, cloud.time, cloud.stamp, cloud.frame)
