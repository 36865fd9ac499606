"""A spinning lidar's sweep under the vehicle's motion, and its undoing (deskewing).

A spinning lidar reports each point in its frame at the point's own firing time. While the
vehicle drives and turns, one revolution (0.1 s at 10 Hz) is therefore not a snapshot: a
turn at ``yaw_rate`` scales the sweep's azimuths by ``1 + yaw_rate * T / 2pi`` (clockwise
sweep), which a lidar-camera extrinsic mimics with a shift along the camera's optical axis
(4-6 cm in the turns of KITTI drive 0005; docs/targetless.md, "Which frames").

Two ways to undo it: :func:`deskew_to_forward` from a planar speed and yaw rate and each
point's azimuth (KITTI raw, whose clouds carry no per-point times), and
:func:`deskew_with_trajectory` from each point's own firing time and the lidar's poses over
the sweep (ROS bags with odometry or ``/tf``, a dataset's trajectory file).
:func:`lidar_motion` and :func:`lidar_twist` give the lidar's motion between two times and
its velocity at one, from the same poses; :func:`deskew_sweeps_to_images` applies all three
to a recording's frames.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from camlidar.data.sensors import Image, PointCloud
from camlidar.data.trajectory import Trajectory
from camlidar.errors import InputFormatError
from camlidar.geometry import se3

__all__ = ["MAX_POSE_GAP_S", "TWIST_STEP_S", "deskew_sweeps_to_images", "deskew_to_forward",
           "deskew_with_trajectory", "lidar_motion", "lidar_twist"]

# The longest time between two poses that deskew_with_trajectory and lidar_motion
# interpolate across (2.5 revolutions at 10 Hz; odometry runs at 10-100 Hz).
MAX_POSE_GAP_S = 0.25
# lidar_twist's finite-difference step: at most the spacing of 100 Hz odometry either side,
# so it resolves what the poses resolve; its error is second order in it (below 1e-6 of the
# velocity in a 0.3 rad/s turn).
TWIST_STEP_S = 0.005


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


def deskew_with_trajectory(cloud: PointCloud, T_world_lidar: Trajectory, t_ref: float,
                           what: str = "sweep") -> tuple[PointCloud, float]:
    """Points as the lidar would have measured them all at once at time ``t_ref``.

    ``cloud``: (N, 3) points, each in the lidar frame of its own firing time
    ``cloud.time`` (N,) (absolute seconds, required). ``T_world_lidar``: poses of the lidar
    frame (not the vehicle's: compose the mounting first) covering every firing time and
    ``t_ref``; it is interpolated, never extrapolated. Each point becomes
    ``T_world_lidar(t_ref)^-1 T_world_lidar(t_i) p_i``, exact for any motion the
    trajectory resolves (no planar or first-order assumption). ``what`` names the cloud in
    errors.

    Returns ``(cloud in the lidar frame at t_ref, largest point shift in metres)``; the
    result's ``stamp`` is ``t_ref`` and its ``time`` is ``None`` (it is a snapshot now).
    """
    if cloud.time is None:
        raise InputFormatError(
            f"{what}: deskewing needs each point's time, and the cloud has no time field"
        )
    times, index = np.unique(cloud.time, return_inverse=True)
    _check_covered(T_world_lidar, min(float(times.min(initial=t_ref)), t_ref),
                   max(float(times.max(initial=t_ref)), t_ref), what, "its points and image")
    # One pose per distinct firing time (a spinning lidar fires its lasers together), and
    # the reference's, in one interpolation.
    T = T_world_lidar.interpolate(np.r_[t_ref, times])
    T_ref_i = np.einsum("ij,njk->nik", se3.inverse(T[0]), T[1:])
    R, t = T_ref_i[index, :3, :3], T_ref_i[index, :3, 3]
    xyz = np.einsum("nij,nj->ni", R, cloud.xyz) + t
    shift = float(np.max(np.linalg.norm(xyz - cloud.xyz, axis=1))) if len(cloud) else 0.0
    return (PointCloud(xyz, cloud.intensity, cloud.ring, None, float(t_ref), cloud.frame),
            shift)


def lidar_motion(T_world_lidar: Trajectory, t_from: float, t_to: float,
                 what: str = "image") -> NDArray[np.float64]:
    """(4, 4) ``T_lidar(t_to)_lidar(t_from)``: maps points of the lidar frame at ``t_from``
    into the lidar frame at ``t_to`` (the same poses and checks as
    :func:`deskew_with_trajectory`)."""
    _check_covered(T_world_lidar, min(t_from, t_to), max(t_from, t_to), what, "its times")
    T_to, T_from = T_world_lidar.interpolate(np.array([t_to, t_from]))
    return np.asarray(se3.inverse(T_to) @ T_from, dtype=np.float64)


def lidar_twist(T_world_lidar: Trajectory, t: float, what: str = "image",
                step: float = TWIST_STEP_S) -> NDArray[np.float64]:
    """(6,) the lidar's velocity ``(v, omega)`` at time ``t``, in the lidar frame at ``t``.

    ``v`` (m/s) is the lidar origin's velocity and ``omega`` (rad/s) its angular velocity,
    both in the lidar's own axes then (the body twist, (rho, phi) order of
    :func:`~camlidar.geometry.se3.se3_exp`): ``T_world_lidar(t + dt) ~= T_world_lidar(t) @
    se3_exp(dt * twist)``. From the interpolated poses (:meth:`Trajectory.interpolate`, the
    same as :func:`deskew_with_trajectory` uses) ``step`` seconds either side: the mean of
    the forward difference ``se3_log(T(t)^-1 T(t + step)) / step`` and the backward one
    ``se3_log(T(t - step)^-1 T(t)) / step``. Both are the twist in the frame at ``t`` (a
    relative motion's log is unchanged by its own adjoint), and their mean is exact for a
    constant body twist where ``t`` and ``t +- step`` are pose times (between poses the
    translation is interpolated along a chord) and second order in ``step`` otherwise. Never
    extrapolated: where ``t +- step`` leaves the trajectory's span, the one-sided difference
    inside it (over at most ``step``, shortened only where the span is shorter). Raises
    InputFormatError for ``t`` outside the span, a gap of more than :data:`MAX_POSE_GAP_S`
    around it (the checks of :func:`lidar_motion`), or a single pose; ``what`` names the
    time in errors.
    """
    if not (np.isfinite(step) and step > 0):
        raise InputFormatError(f"{what}: twist step must be a positive number of seconds, "
                               f"got {step}")
    t = float(t)
    _check_covered(T_world_lidar, t, t, what, "its time")
    lo, hi = float(T_world_lidar.stamps[0]), float(T_world_lidar.stamps[-1])
    t_back, t_fwd = t - step, t + step
    back, fwd = t_back >= lo, t_fwd <= hi
    if not (back or fwd):  # the poses span less than a step either side: the longer side
        if max(hi - t, t - lo) <= 0.0:
            raise InputFormatError(
                f"{what}: the lidar's velocity needs poses either side of {t:.6f} s, the "
                f"trajectory has one pose only"
            )
        fwd = hi - t >= t - lo
        back = not fwd
        t_back, t_fwd = lo, hi
    a, b = (t_back if back else t), (t_fwd if fwd else t)
    _check_covered(T_world_lidar, a, b, what, "its velocity's poses")
    T_a, T_t, T_b = T_world_lidar.interpolate(np.array([a, t, b]))
    # The steps as the floats interpolated at (t + step rounds to the stamps' resolution).
    diffs = []
    if fwd:
        diffs.append(se3.se3_log(se3.inverse(T_t) @ T_b) / (b - t))
    if back:
        diffs.append(se3.se3_log(se3.inverse(T_a) @ T_t) / (t - a))
    return np.asarray(np.mean(diffs, axis=0), dtype=np.float64)


def deskew_sweeps_to_images(
    T_world_lidar: Trajectory, source: str, clouds: Sequence[PointCloud],
    shots: Sequence[tuple[Image, ...]], where: str, clock_offset: float = 0.0,
) -> tuple[list[PointCloud], list[tuple[NDArray[np.float64], ...] | None],
           list[tuple[NDArray[np.float64], ...] | None], str]:
    """A recording's sweeps deskewed to their images' times.

    ``clouds[n]`` is sweep n with its points' absolute times, ``shots[n]`` its images, one
    per camera, camera 0 first; an image stamped ``s`` was taken at ``s + clock_offset`` on
    the trajectory's (the lidar's) clock. Returns, per sweep: the cloud deskewed to camera
    0's image time (:func:`deskew_with_trajectory`); for a rig, each camera's lidar motion
    from that time to its own image's (``ScanImageFrame.T_lidar_at_image``; None for one
    camera); every camera's (6,) lidar twist at its image time
    (``ScanImageFrame.lidar_twist_at_image``); and one report line naming ``source`` (where
    the poses came from). ``where`` names the recording in errors.
    """
    out, motions, shifts = [], [], []
    twists: list[tuple[NDArray[np.float64], ...] | None] = []
    for n, (cloud, shot) in enumerate(zip(clouds, shots, strict=True)):
        what = f"{where}: sweep {n} (stamp {cloud.stamp:.6f} s)"
        times = [img.stamp + clock_offset for img in shot]
        fixed, shift = deskew_with_trajectory(cloud, T_world_lidar, times[0], what)
        out.append(fixed)
        shifts.append(shift)
        # A rig's further cameras may take their images at other instants (cameras on
        # separate clocks): the lidar's motion from camera 0's time to each one's.
        motions.append(None if len(shot) == 1 else (np.eye(4), *(
            lidar_motion(T_world_lidar, times[0], t, f"{what}, camera {img.frame!r}")
            for img, t in zip(shot[1:], times[1:], strict=True))))
        twists.append(tuple(lidar_twist(T_world_lidar, t, f"{what}, camera {img.frame!r}")
                            for img, t in zip(shot, times, strict=True)))
    note = (f"{len(out)} sweeps deskewed to their images' times with {source} "
            f"(points moved by up to {100 * max(shifts):.1f} cm)")
    if clock_offset != 0.0:
        note += (f"; camera stamps {1000 * clock_offset:+.1f} ms as the lidar's clock "
                 "(clock_offset)")
    if len(shots[0]) > 1:
        dt = max(abs(img.stamp - shot[0].stamp) for shot in shots for img in shot)
        note += (f"; the rig's images are up to {1000 * dt:.1f} ms from camera 0's, the "
                 "lidar's motion to each one's time applied per camera")
    return out, motions, twists, note


def _check_covered(T_world_lidar: Trajectory, first: float, last: float, what: str,
                   span: str) -> None:
    """Refuse ``[first, last]`` outside the poses (never extrapolated) or across a gap in
    them: interpolating across a dropped topic would use a motion never measured."""
    stamps = T_world_lidar.stamps
    lo, hi = float(stamps[0]), float(stamps[-1])
    if first < lo - 1e-9 or last > hi + 1e-9:
        raise InputFormatError(
            f"{what}: {span} span [{first:.6f}, {last:.6f}] s, outside the trajectory's "
            f"[{lo:.6f}, {hi:.6f}] s (it is never extrapolated)"
        )
    # the poses bracketing [first, last]: the last at or before it to the first at or after
    i0 = max(int(np.searchsorted(stamps, first, side="right")) - 1, 0)
    i1 = min(int(np.searchsorted(stamps, last, side="left")), len(stamps) - 1)
    gap = float(np.max(np.diff(stamps[i0:i1 + 1]), initial=0.0))
    if gap > MAX_POSE_GAP_S:
        raise InputFormatError(
            f"{what}: the trajectory has a gap of {gap:.3f} s across {span} "
            f"(at most {MAX_POSE_GAP_S} s between poses is interpolated)"
        )
