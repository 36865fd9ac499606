"""Deskewing a spinning sweep under planar motion (``data.sweep_motion``)."""

from __future__ import annotations

import numpy as np

from camlidar.data.sensors import PointCloud
from camlidar.data.sweep_motion import deskew_to_forward


def test_deskew_moves_points_by_the_motion_since_their_firing() -> None:
    c = PointCloud(np.array([[10.0, 0.0, 1.0], [0.0, 10.0, 1.0], [0.0, -10.0, 1.0]]))
    out = deskew_to_forward(c, speed=5.0, yaw_rate=0.0)
    # Forward point: fired at the forward instant, stays.
    assert np.array_equal(out.xyz[0], c.xyz[0])
    # Clockwise sweep: the left point (azimuth +90 deg) was fired 25 ms before the forward
    # instant, when the car was 12.5 cm further back, so by then it is 12.5 cm further
    # behind; the right one, 25 ms after, 12.5 cm further ahead.
    assert np.allclose(out.xyz[1], [-0.125, 10.0, 1.0])
    assert np.allclose(out.xyz[2], [0.125, -10.0, 1.0])
    # An anticlockwise sweep fires them the other way round.
    ccw = deskew_to_forward(c, speed=5.0, yaw_rate=0.0, clockwise=False)
    assert np.allclose(ccw.xyz[1:], [[0.125, 10.0, 1.0], [-0.125, -10.0, 1.0]])
    # Turning left at 0.2 rad/s: by the forward instant the car has turned 0.29 deg further
    # left than when it saw the left point, which therefore lies that much further right.
    turn = deskew_to_forward(c, speed=0.0, yaw_rate=0.2)
    left_az = np.degrees(np.arctan2(turn.xyz[1, 1], turn.xyz[1, 0]))
    assert np.isclose(left_az, 90.0 - np.degrees(0.2 * 0.025), atol=1e-9)
    assert np.array_equal(deskew_to_forward(c, 0.0, 0.0).xyz, c.xyz)
