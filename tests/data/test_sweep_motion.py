"""Deskewing a spinning sweep under planar motion (``data.sweep_motion``)."""

from __future__ import annotations

import numpy as np
import pytest

from camlidar.data.sensors import PointCloud
from camlidar.data.sweep_motion import deskew_to_forward, deskew_with_trajectory
from camlidar.data.trajectory import Trajectory
from camlidar.errors import InputFormatError
from camlidar.geometry import se3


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


def _drive(stamps: np.ndarray, speed: float, yaw_rate: float) -> Trajectory:
    """Lidar poses of a planar drive from a pose somewhere in the world."""
    T0 = se3.transform_from_xyz_rpy([3.0, -2.0, 0.5, 0.01, -0.02, 1.1])
    return Trajectory(stamps, np.array([
        T0 @ se3.transform_from_xyz_rpy([speed * t, 0, 0, 0, 0, yaw_rate * t]) for t in stamps
    ]))


def test_trajectory_deskew_agrees_with_the_planar_one_and_refuses_gaps() -> None:
    # A clockwise sweep around the forward instant t = 0: azimuth a fired a / 2pi * 0.1 s
    # before it (deskew_to_forward's convention).
    az = np.linspace(-np.pi + 0.01, np.pi, 400)
    xyz = np.column_stack([20 * np.cos(az), 20 * np.sin(az), np.full(az.size, 1.0)])
    times = -az / (2 * np.pi) * 0.1
    c = PointCloud(xyz, time=times, stamp=-0.05)
    traj = _drive(np.arange(-0.1, 0.1001, 0.01), speed=5.0, yaw_rate=0.3)
    out, shift = deskew_with_trajectory(c, traj, 0.0)
    # Exact: the pose at each firing time in the pose at t = 0 (this drive's poses are
    # linear in t, so interpolating them is exact too).
    M = np.array([se3.transform_from_xyz_rpy([5.0 * t, 0, 0, 0, 0, 0.3 * t]) for t in times])
    want = np.einsum("nij,nj->ni", M[:, :3, :3], xyz) + M[:, :3, 3]
    assert np.max(np.abs(out.xyz - want)) < 1e-9
    # The planar deskew is first order in one revolution's motion: they differ by at most
    # speed * yaw_rate * dt^2 = 3.75 mm at the sweep's back (dt = 50 ms).
    planar = deskew_to_forward(c, speed=5.0, yaw_rate=0.3)
    assert np.max(np.linalg.norm(out.xyz - planar.xyz, axis=1)) < 3.8e-3
    assert out.time is None and out.stamp == 0.0
    assert shift == pytest.approx(float(np.max(np.linalg.norm(out.xyz - xyz, axis=1))))
    # at the back (50 ms from t = 0): 0.25 m driven and 0.015 rad x 20 m turned, 0.40 m
    assert 0.35 < shift < 0.45
    # Poses 0.3 s apart across the sweep: refused, not interpolated.
    sparse = _drive(np.array([-0.4, -0.1, 0.2, 0.5]), speed=5.0, yaw_rate=0.3)
    with pytest.raises(InputFormatError, match=r"gap of 0\.300 s"):
        deskew_with_trajectory(c, sparse, 0.0)
    with pytest.raises(InputFormatError, match="outside the trajectory"):
        deskew_with_trajectory(c, traj, 0.2)
    with pytest.raises(InputFormatError, match="no time field"):
        deskew_with_trajectory(PointCloud(xyz), traj, 0.0)
