"""Deskewing a spinning sweep under planar motion (``data.sweep_motion``)."""

from __future__ import annotations

import numpy as np
import pytest

from camlidar.data.sensors import PointCloud
from camlidar.data.sweep_motion import (
    TWIST_STEP_S,
    deskew_to_forward,
    deskew_with_trajectory,
    lidar_twist,
)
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


_T0 = se3.transform_from_xyz_rpy([3.0, -2.0, 0.5, 0.01, -0.02, 1.1])


def test_lidar_twist_recovers_a_constant_body_twist_and_never_extrapolates() -> None:
    # T0 @ exp(t xi): the body twist is xi at every t, in the body frame of then.
    xi = np.array([4.0, 0.3, -0.1, 0.02, -0.03, 0.19])
    stamps = 1000.0 + np.arange(41) * TWIST_STEP_S  # poses one step apart over 0.2 s
    traj = Trajectory(stamps, np.array([_T0 @ se3.se3_exp((t - 1000.0) * xi) for t in stamps]))
    # at a pose: t +- step are poses too, so both differences are exact logs
    for t in stamps[1:-1:7]:
        np.testing.assert_allclose(lidar_twist(traj, t), xi, rtol=0, atol=1e-9)
    # at the ends, one-sided inside the span (interpolating past it would raise): exact too
    first, last = lidar_twist(traj, stamps[0]), lidar_twist(traj, stamps[-1])
    np.testing.assert_allclose(first, xi, rtol=0, atol=1e-9)
    np.testing.assert_allclose(last, xi, rtol=0, atol=1e-9)
    T = traj.interpolate(stamps[-2:])
    back = se3.se3_log(se3.inverse(T[0]) @ T[1]) / (stamps[-1] - stamps[-2])
    np.testing.assert_allclose(last, back, rtol=0, atol=1e-12)
    # between poses the trajectory's translation is interpolated linearly (a chord of the
    # helix): measured 4.6e-7 m/s off, rotation exact (slerp is the constant rate)
    off = lidar_twist(traj, stamps[3] + 0.4 * TWIST_STEP_S) - xi
    assert np.max(np.abs(off[:3])) < 2e-6 and np.max(np.abs(off[3:])) < 1e-12, off
    # poses spanning less than a step either side: the whole span, one-sided
    ends = np.array([1000.0, 1000.003])
    short = Trajectory(ends, np.array([_T0 @ se3.se3_exp((t - 1000.0) * xi) for t in ends]))
    for t in ends:
        np.testing.assert_allclose(lidar_twist(short, t), xi, rtol=0, atol=1e-9)


def test_lidar_twist_is_in_the_frame_of_its_time() -> None:
    # T0 exp(t x1) exp(t x2): body twist Ad(exp(-t x2)) x1 + x2, changing with t. The mean
    # of the forward and backward differences is second order in the step: measured 7.6e-7
    # off at 5 ms, where the forward difference alone is 2.2e-3 off (first order).
    x1 = np.array([4.0, 0.3, -0.1, 0.02, -0.03, 0.19])
    x2 = np.array([0.5, -0.2, 0.1, 0.3, 0.1, -0.2])
    stamps = np.arange(200) * TWIST_STEP_S
    traj = Trajectory(stamps, np.array([_T0 @ se3.se3_exp(t * x1) @ se3.se3_exp(t * x2)
                                        for t in stamps]))
    t = float(stamps[100])
    want = se3.adjoint(se3.se3_exp(-t * x2)) @ x1 + x2
    got = lidar_twist(traj, t)
    assert np.max(np.abs(got - want)) < 2e-6, got - want
    T_t, T_next = traj.interpolate([t, t + TWIST_STEP_S])
    forward = se3.se3_log(se3.inverse(T_t) @ T_next) / TWIST_STEP_S
    assert np.max(np.abs(forward - want)) > 1e-3
    # in the world's axes instead (the spatial twist), it would be far off
    assert np.max(np.abs(se3.adjoint(T_t) @ want - want)) > 1.0


def test_lidar_twist_refuses_gaps_and_times_outside() -> None:
    sparse = _drive(np.array([-0.4, -0.1, 0.2, 0.5]), speed=5.0, yaw_rate=0.3)
    with pytest.raises(InputFormatError, match=r"image: the trajectory has a gap of 0\.300 s"):
        lidar_twist(sparse, 0.0)
    traj = _drive(np.arange(-0.1, 0.1001, 0.01), speed=5.0, yaw_rate=0.3)
    with pytest.raises(InputFormatError, match=r"camera 1: its time span .* outside the "
                                               r"trajectory's .* never extrapolated"):
        lidar_twist(traj, 0.2, "camera 1")
    # a gap just beyond the step: the poses either side of t are close, the next one is not
    gappy = _drive(np.array([0.0, 0.004, 0.3]), speed=5.0, yaw_rate=0.3)
    with pytest.raises(InputFormatError, match=r"gap of 0\.296 s across its velocity's poses"):
        lidar_twist(gappy, 0.002)
    with pytest.raises(InputFormatError, match="one pose only"):
        lidar_twist(_drive(np.array([0.0]), 5.0, 0.3), 0.0)
    # _drive goes straight along the x of its pose at t = 0 while turning: 30 ms on, that
    # velocity in the lidar frame of then points 0.009 rad to its right (its change over the
    # step, second order: measured 9.4e-7 m/s)
    a = 0.3 * 0.03
    np.testing.assert_allclose(lidar_twist(traj, 0.03),
                               [5.0 * np.cos(a), -5.0 * np.sin(a), 0, 0, 0, 0.3],
                               rtol=0, atol=3e-6)
