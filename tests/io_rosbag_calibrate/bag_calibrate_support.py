"""Simulated scan-image / motion-lrf / lrf-target observations written into ROS bags.

Also the same data as the bag reader returns it (float32 scan ranges, decoded header stamps,
poses through quaternions), for calibrating directly and comparing.
"""

from __future__ import annotations

import dataclasses
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "io_rosbag"))
from rosbag_test_writers import Msgs, write_bag

from camlidar.data.lrf_target import LrfTargetObservations, LrfTargetSnapshot
from camlidar.data.motion_lrf import MotionLrfObservations
from camlidar.data.scan_image import ScanImageFrame, ScanImageObservations
from camlidar.data.sensors import Image, LaserScan, PointCloud
from camlidar.data.trajectory import Trajectory
from camlidar.geometry import se3
from camlidar.sim.registry import SimulatedDataset
from camlidar.sim.spinning_lidar import simulate_spinning_lidar

T0_NS = 1_700_000_000_000_000_000  # bag clock starts here; sim stamps start at 0
F8, U2 = 8, 4  # PointField datatypes
CAM, INFO, CLOUD, SCAN, ODOM = ("/cam0/image_raw", "/cam0/camera_info", "/velodyne_points",
                                "/scan", "/odom")


def stamp_ns(t: float) -> int:
    return T0_NS + round(t * 1e9)


def decoded(t: float) -> float:
    """The float the reader makes of header stamp ``t``: ``sec + 1e-9 * nanosec``."""
    sec, nsec = divmod(stamp_ns(t), 1_000_000_000)
    return sec + nsec * 1e-9


def quat_roundtrip(T: np.ndarray) -> np.ndarray:
    """``T`` as it comes back from a ROS transform / pose (quaternion + translation)."""
    q = se3.quat_xyzw_from_matrix(T[:3, :3])
    return se3.make_transform(se3.matrix_from_quat_xyzw(np.asarray(q)), T[:3, 3])


def _hdr(m: Msgs, t: float, frame: str) -> Any:
    sec, nsec = divmod(stamp_ns(t), 1_000_000_000)
    return m.header(sec, nsec, frame)


def _image_msg(m: Msgs, img: Image, rgb: bool) -> Any:
    px = np.asarray(img.pixels, dtype=np.uint8)
    h, w = px.shape[:2]
    if rgb:
        px = np.ascontiguousarray(np.repeat(px[:, :, None], 3, axis=2))
        return m.image(_hdr(m, img.stamp, img.frame), "rgb8", h, w, 3 * w, px.tobytes())
    return m.image(_hdr(m, img.stamp, img.frame), "mono8", h, w, w, px.tobytes())


def _info_msg(m: Msgs, cam: Any, t: float, zero_focal: bool = False,
              rect: tuple[Any, Any] | None = None) -> Any:
    K = np.array(cam.K, dtype=np.float64)
    if zero_focal:
        K[0, 0] = 0.0
    R, P = rect if rect is not None else (None, None)
    return m.camera_info(_hdr(m, t, cam.frame), cam.width, cam.height, "plumb_bob", K,
                         np.asarray(cam.dist, dtype=np.float64), R, P)


def stereo_rectification(cameras: Any, T_cam1_cam0: Any) -> list[tuple[Any, Any]]:
    """``(R, P)`` of each camera of a pair, as a stereo calibration's CameraInfo carries
    them (OpenCV's ``stereoRectify``: its R1 R2 P1 P2 are ROS's R and P)."""
    c0, c1 = cameras
    T = np.asarray(T_cam1_cam0, dtype=np.float64)
    R1, R2, P1, P2, *_ = cv2.stereoRectify(
        np.asarray(c0.K, np.float64), np.asarray(c0.dist, np.float64)[:5],
        np.asarray(c1.K, np.float64), np.asarray(c1.dist, np.float64)[:5],
        (c0.width, c0.height), T[:3, :3], T[:3, 3].reshape(3, 1), alpha=0)
    return [(R1, P1), (R2, P2)]


def _cloud_msg(m: Msgs, c: PointCloud) -> Any:
    n = len(c)
    rec = np.zeros(n, dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("intensity", "<f8"),
                             ("ring", "<u2"), ("pad", "u1", 6)])
    rec["x"], rec["y"], rec["z"] = c.xyz[:, 0], c.xyz[:, 1], c.xyz[:, 2]
    rec["intensity"] = c.intensity
    rec["ring"] = c.ring
    fields = [m.point_field("x", 0, F8), m.point_field("y", 8, F8), m.point_field("z", 16, F8),
              m.point_field("intensity", 24, F8), m.point_field("ring", 32, U2)]
    return m.cloud(_hdr(m, c.stamp, c.frame), fields, rec.tobytes(), 1, n, 40, 40 * n, False)


def _scan_msg(m: Msgs, s: LaserScan) -> Any:
    inc = float(s.angles[1] - s.angles[0])
    inten = np.zeros(0) if s.intensities is None else np.asarray(s.intensities)
    return m.laser_scan(_hdr(m, s.stamp, s.frame), float(s.angles[0]), inc,
                        np.asarray(s.ranges), inten, 0.0, 1000.0, 0.0)


def _tf_msg(m: Msgs, parent: str, child: str, T: np.ndarray) -> Any:
    return m.tf_message([m.transform_stamped(_hdr(m, 0.0, parent), child, T)])


def write_scan_image_bag(base: Path, storage: str, obs: ScanImageObservations,
                         extra_image_at: float | None = None,
                         zero_focal: bool = False) -> Path:
    """Camera 0's images, CameraInfo, the sweeps and the nominal on /tf_static."""
    m = Msgs(storage)
    cam = obs.cameras[0]
    recs: list[tuple[str, str, int, Any]] = []
    if obs.nominal is not None:
        recs.append(("/tf_static", "tf2_msgs/msg/TFMessage", stamp_ns(0.0),
                     _tf_msg(m, cam.frame, obs.lidar_frame, obs.nominal)))
    for fr in obs.frames:
        img = fr.images[0]
        recs.append((INFO, "sensor_msgs/msg/CameraInfo", stamp_ns(img.stamp),
                     _info_msg(m, cam, img.stamp, zero_focal)))
        recs.append((CAM, "sensor_msgs/msg/Image", stamp_ns(img.stamp), _image_msg(m, img, False)))
        recs.append((CLOUD, "sensor_msgs/msg/PointCloud2", stamp_ns(fr.cloud.stamp),
                     _cloud_msg(m, fr.cloud)))
    if extra_image_at is not None:
        img = replace(obs.frames[0].images[0], stamp=extra_image_at)
        recs.append((CAM, "sensor_msgs/msg/Image", stamp_ns(extra_image_at),
                     _image_msg(m, img, False)))
    recs.sort(key=lambda r: r[2])
    return write_bag(base, m, recs)


def scan_image_as_read(obs: ScanImageObservations) -> ScanImageObservations:
    """Camera 0's data as the bag reader returns it (stamps decoded, nominal via quaternion)."""
    cam = obs.cameras[0]
    frames = tuple(
        ScanImageFrame(
            PointCloud(fr.cloud.xyz, fr.cloud.intensity, fr.cloud.ring, None,
                       decoded(fr.cloud.stamp), fr.cloud.frame),
            (Image(fr.images[0].pixels, decoded(fr.images[0].stamp), cam.frame),),
            f"{k:04d}",
        )
        for k, fr in enumerate(obs.frames)
    )
    nominal = None if obs.nominal is None else quat_roundtrip(obs.nominal)
    return ScanImageObservations((cam,), (np.eye(4),), frames, obs.lidar_frame, nominal, "")


def write_motion_lrf_bag(base: Path, storage: str, obs: MotionLrfObservations,
                         T_base_lrf: np.ndarray | None = None, link: bool = True) -> Path:
    """RGB images, CameraInfo, LaserScans and Odometry of the LRF.

    With ``T_base_lrf`` the odometry is of ``base_link`` instead, tied to the LRF on
    ``/tf_static`` (unless ``link`` is false).
    """
    m = Msgs(storage)
    cam = obs.camera
    recs: list[tuple[str, str, int, Any]] = []
    for img, scan in zip(obs.images, obs.scans, strict=True):
        recs.append((INFO, "sensor_msgs/msg/CameraInfo", stamp_ns(img.stamp),
                     _info_msg(m, cam, img.stamp)))
        recs.append((CAM, "sensor_msgs/msg/Image", stamp_ns(img.stamp), _image_msg(m, img, True)))
        recs.append((SCAN, "sensor_msgs/msg/LaserScan", stamp_ns(scan.stamp), _scan_msg(m, scan)))
    assert obs.odometry is not None
    od = obs.odometry
    body = od.body if T_base_lrf is None else "base_link"
    T_lrf_base = np.eye(4) if T_base_lrf is None else se3.inverse(T_base_lrf)
    if T_base_lrf is not None and link:
        recs.append(("/tf_static", "tf2_msgs/msg/TFMessage", stamp_ns(0.0),
                     _tf_msg(m, "base_link", od.body, T_base_lrf)))
    for t, T in zip(od.stamps, od.T_world_body, strict=True):
        recs.append((ODOM, "nav_msgs/msg/Odometry", stamp_ns(float(t)),
                     m.odometry(_hdr(m, float(t), od.world), body, T @ T_lrf_base)))
    recs.sort(key=lambda r: r[2])
    return write_bag(base, m, recs)


def motion_lrf_as_read(obs: MotionLrfObservations) -> MotionLrfObservations:
    """The same data as the bag reader returns it (float32 scans, RGB, decoded stamps)."""
    imgs = tuple(Image(np.repeat(np.asarray(i.pixels)[:, :, None], 3, axis=2),
                       decoded(i.stamp), i.frame) for i in obs.images)
    scans = [_scan_as_read(s, decoded(s.stamp)) for s in obs.scans]
    assert obs.odometry is not None
    od = obs.odometry
    odo = Trajectory(np.array([decoded(float(t)) for t in od.stamps]),
                     np.array([quat_roundtrip(T) for T in od.T_world_body]), od.world, od.body)
    return MotionLrfObservations(camera=obs.camera, images=imgs, scans=tuple(scans),
                                 odometry=odo, camera_frame=obs.camera_frame,
                                 lrf_frame=obs.lrf_frame)


def _scan_as_read(s: LaserScan, stamp: float) -> LaserScan:
    a0, inc = np.float32(s.angles[0]), np.float32(s.angles[1] - s.angles[0])
    angles = float(a0) + float(inc) * np.arange(s.ranges.size, dtype=np.float64)
    ranges = np.asarray(s.ranges, np.float32).astype(np.float64)
    inten = None if s.intensities is None else np.asarray(s.intensities, np.float32).astype(
        np.float64)
    return LaserScan(angles, ranges, inten, stamp, s.frame, None)


def write_lrf_target_bag(base: Path, storage: str, obs: LrfTargetObservations) -> Path:
    """Snapshot k's image, CameraInfo and scan at ``k`` seconds (the simulator stamps 0)."""
    m = Msgs(storage)
    recs: list[tuple[str, str, int, Any]] = []
    for k, snap in enumerate(obs.snapshots):
        assert snap.image is not None
        t = float(k)
        recs.append((INFO, "sensor_msgs/msg/CameraInfo", stamp_ns(t),
                     _info_msg(m, obs.camera, t)))
        recs.append((CAM, "sensor_msgs/msg/Image", stamp_ns(t),
                     _image_msg(m, replace(snap.image, stamp=t), False)))
        recs.append((SCAN, "sensor_msgs/msg/LaserScan", stamp_ns(t),
                     _scan_msg(m, replace(snap.scan, stamp=t, point_times=None))))
    recs.sort(key=lambda r: r[2])
    return write_bag(base, m, recs)


def lrf_target_as_read(obs: LrfTargetObservations) -> LrfTargetObservations:
    snaps = tuple(
        LrfTargetSnapshot(_scan_as_read(s.scan, decoded(float(k))),
                          replace(s.image, stamp=decoded(float(k))), label=f"{k:04d}")
        for k, s in enumerate(obs.snapshots) if s.image is not None
    )
    return LrfTargetObservations(obs.camera, obs.target, snaps, obs.pixel_sigma,
                                 obs.range_sigma, obs.lrf_frame)


def cam_topics(k: int) -> tuple[str, str]:
    """Image and CameraInfo topics of rig camera ``k``."""
    return f"/cam{k}/image_raw", f"/cam{k}/camera_info"


def camera_records(m: Msgs, cameras: Any, images: Any,
                   rects: Any = None) -> list[tuple[str, str, int, Any]]:
    """The CameraInfo and Image records of one frame's images, camera k on ``cam_topics(k)``
    (with ``rects``, camera k's CameraInfo carries ``rects[k]``'s R and P)."""
    recs: list[tuple[str, str, int, Any]] = []
    for k, (cam, img) in enumerate(zip(cameras, images, strict=True)):
        image, info = cam_topics(k)
        recs.append((info, "sensor_msgs/msg/CameraInfo", stamp_ns(img.stamp),
                     _info_msg(m, cam, img.stamp, rect=None if rects is None else rects[k])))
        recs.append((image, "sensor_msgs/msg/Image", stamp_ns(img.stamp),
                     _image_msg(m, img, False)))
    return recs


def write_rig_scan_image_bag(base: Path, storage: str, obs: ScanImageObservations,
                             link: bool = True, extra_image_at: float | None = None,
                             rectified: bool = False) -> Path:
    """Every camera's images and CameraInfo, the sweeps, the rig and the nominal on /tf_static.

    Camera k > 0 is tied to camera 0 by ``T_cam_rig[k]`` (unless ``link`` is false); with
    ``extra_image_at`` camera 1 has one image more, with no sweep or camera-0 partner; with
    ``rectified`` a pair's CameraInfo carry its stereo rectification.
    """
    rects = stereo_rectification(obs.cameras, obs.T_cam_rig[1]) if rectified else None
    m = Msgs(storage)
    c0 = obs.cameras[0]
    tf = [m.transform_stamped(_hdr(m, 0.0, c0.frame), obs.lidar_frame, obs.nominal)]
    if link:
        tf += [m.transform_stamped(_hdr(m, 0.0, cam.frame), c0.frame, T)
               for cam, T in zip(obs.cameras[1:], obs.T_cam_rig[1:], strict=True)]
    recs: list[tuple[str, str, int, Any]] = [
        ("/tf_static", "tf2_msgs/msg/TFMessage", stamp_ns(0.0), m.tf_message(tf))]
    for fr in obs.frames:
        recs += camera_records(m, obs.cameras, fr.images, rects)
        recs.append((CLOUD, "sensor_msgs/msg/PointCloud2", stamp_ns(fr.cloud.stamp),
                     _cloud_msg(m, fr.cloud)))
    if extra_image_at is not None:
        img = replace(obs.frames[0].images[1], stamp=extra_image_at)
        recs.append((cam_topics(1)[0], "sensor_msgs/msg/Image", stamp_ns(extra_image_at),
                     _image_msg(m, img, False)))
    recs.sort(key=lambda r: r[2])
    return write_bag(base, m, recs)


def write_pushbroom_bag(base: Path, storage: str, obs: Any, odometry: bool = True,
                        T_base_lrf: np.ndarray | None = None, rectified: bool = False) -> Path:
    """A push-broom drive: the rig's images + CameraInfo, the LRF scans, the base's poses
    (as Odometry, or as /tf ``world`` -> ``base`` when ``odometry`` is false), and each
    camera's mounting ``T_cam_base`` (and ``T_base_lrf`` if given) on /tf_static; with
    ``rectified``, camera 0's mounting alone, and the pair's CameraInfo carry its stereo
    rectification."""
    m = Msgs(storage)
    d = obs.drives[0]
    base_frame = obs.rig.rig_frame
    mounted = list(zip(obs.cameras, obs.T_cam_base, strict=True))
    rects = None
    if rectified:
        T0, T1 = obs.T_cam_base
        rects = stereo_rectification(obs.cameras, T1 @ se3.inverse(T0))
        mounted = mounted[:1]
    # A tf tree: the base is every camera's parent.
    tf = [m.transform_stamped(_hdr(m, 0.0, base_frame), cam.frame, se3.inverse(T))
          for cam, T in mounted]
    if T_base_lrf is not None:
        tf.append(m.transform_stamped(_hdr(m, 0.0, base_frame), obs.lrf_frame, T_base_lrf))
    recs: list[tuple[str, str, int, Any]] = [
        ("/tf_static", "tf2_msgs/msg/TFMessage", stamp_ns(0.0), m.tf_message(tf))]
    for k, (cam, seq) in enumerate(zip(obs.cameras, d.images, strict=True)):
        image, info = cam_topics(k)
        for img in seq:
            recs.append((info, "sensor_msgs/msg/CameraInfo", stamp_ns(img.stamp),
                         _info_msg(m, cam, img.stamp, rect=None if rects is None else rects[k])))
            recs.append((image, "sensor_msgs/msg/Image", stamp_ns(img.stamp),
                         _image_msg(m, img, False)))
    for s in d.scans:
        dt = float(s.point_times[1] - s.point_times[0])
        inc = float(s.angles[1] - s.angles[0])
        inten = np.zeros(0) if s.intensities is None else np.asarray(s.intensities)
        recs.append((SCAN, "sensor_msgs/msg/LaserScan", stamp_ns(s.stamp),
                     m.laser_scan(_hdr(m, s.stamp, s.frame), float(s.angles[0]), inc,
                                  np.asarray(s.ranges), inten, 0.0, 1000.0, dt)))
    tr = d.trajectory
    for t, T in zip(tr.stamps, tr.T_world_body, strict=True):
        if odometry:
            recs.append((ODOM, "nav_msgs/msg/Odometry", stamp_ns(float(t)),
                         m.odometry(_hdr(m, float(t), tr.world), tr.body, T)))
        else:
            recs.append(("/tf", "tf2_msgs/msg/TFMessage", stamp_ns(float(t)),
                         m.tf_message([m.transform_stamped(_hdr(m, float(t), tr.world),
                                                           tr.body, T)])))
    recs.sort(key=lambda r: r[2])
    return write_bag(base, m, recs)


def write_board_scan_bag(base: Path, storage: str, obs: Any) -> Path:
    """View k's RGB image, CameraInfo and xyz-only cloud at ``k`` seconds."""
    m = Msgs(storage)
    cam = obs.camera
    recs: list[tuple[str, str, int, Any]] = []
    for k, v in enumerate(obs.views):
        t = float(k)
        px = np.ascontiguousarray(np.asarray(v.image.pixels, dtype=np.uint8))
        h, w = px.shape[:2]
        recs.append((INFO, "sensor_msgs/msg/CameraInfo", stamp_ns(t), _info_msg(m, cam, t)))
        recs.append((CAM, "sensor_msgs/msg/Image", stamp_ns(t),
                     m.image(_hdr(m, t, cam.frame), "rgb8", h, w, 3 * w, px.tobytes())))
        xyz = np.ascontiguousarray(v.cloud.xyz, dtype="<f8")
        fields = [m.point_field("x", 0, F8), m.point_field("y", 8, F8),
                  m.point_field("z", 16, F8)]
        n = xyz.shape[0]
        recs.append((CLOUD, "sensor_msgs/msg/PointCloud2", stamp_ns(t),
                     m.cloud(_hdr(m, t, obs.lidar_frame), fields, xyz.tobytes(), 1, n, 24,
                             24 * n, False)))
    recs.sort(key=lambda r: r[2])
    return write_bag(base, m, recs)


# --- a moving drive with odometry (test_bag_deskew.py, test_bag_clock_offset.py) ---------

SPEED, YAW_RATE = 4.0, 0.19
GAP = 1.0  # seconds between the simulated stops in the bag (their sweeps must not overlap)
T_BASE_LIDAR = se3.transform_from_xyz_rpy([0.8, 0.0, 1.7, 0.0, 0.0, 0.02])


def drive_motion(d: np.ndarray | float, speed: float = SPEED,
                 yaw_rate: float = YAW_RATE) -> np.ndarray:
    """(M, 4, 4) the lidar's pose ``d`` seconds after the forward instant, in its pose then
    (the simulator's planar motion: ``speed * d`` along that pose's x, turned ``yaw_rate *
    d``); its twist at ``d = 0`` is ``(speed, 0, 0, 0, 0, yaw_rate)``."""
    ds = np.atleast_1d(np.asarray(d, dtype=np.float64))
    c, s = np.cos(yaw_rate * ds), np.sin(yaw_rate * ds)
    T = np.zeros((ds.size, 4, 4))
    T[:, 0, 0], T[:, 0, 1], T[:, 1, 0], T[:, 1, 1] = c, -s, s, c
    T[:, 2, 2] = T[:, 3, 3] = 1.0
    T[:, 0, 3] = speed * ds
    return T


def spaced_stops(obs: ScanImageObservations) -> ScanImageObservations:
    """The stops ``GAP`` seconds apart (the simulator's are 0.1 s apart, each its own pose)."""
    frames = []
    for k, f in enumerate(obs.frames):
        dt = k * GAP - 0.1 * k
        c = f.cloud
        assert c.time is not None
        cloud = PointCloud(c.xyz, c.intensity, c.ring, c.time + dt, c.stamp + dt, c.frame)
        images = tuple(dataclasses.replace(img, stamp=img.stamp + dt) for img in f.images)
        frames.append(dataclasses.replace(f, cloud=cloud, images=images))
    return dataclasses.replace(obs, frames=tuple(frames))


def straight_drive_bag(base: Path, **sim_options: Any) -> tuple[SimulatedDataset, Path]:
    """A simulated street of 10 stops at 414 x 125, driven straight at 2-8 m/s (each stop
    its own speed) with ``sim_options`` (e.g. a camera clock or a rolling shutter), and its
    bag: the sweeps in firing order with their time field and the base's odometry at each
    stop's speed (:func:`write_moving_bag`). Returns (the simulated dataset, the bag)."""
    ds = simulate_spinning_lidar(0, scene="street", n_scans=10, width=414, height=125,
                                 speed=5.0, speed_spread=3.0, yaw_rate=0.0, **sim_options)
    speeds = [f.lidar_twist_at_image[0][0] for f in ds.observations.frames]
    return ds, write_moving_bag(base, spaced_stops(ds.observations), speeds=speeds,
                                yaw_rate=0.0)


def timed_cloud_msg(m: Msgs, c: PointCloud) -> Any:
    """x, y, z, intensity, ring and Velodyne's ``time`` (float32 s since the stamp)."""
    assert c.time is not None
    n = len(c)
    rec = np.zeros(n, dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("intensity", "<f8"),
                             ("ring", "<u2"), ("time", "<f4"), ("pad", "u1", 2)])
    rec["x"], rec["y"], rec["z"] = c.xyz[:, 0], c.xyz[:, 1], c.xyz[:, 2]
    rec["intensity"], rec["ring"] = c.intensity, c.ring
    rec["time"] = c.time - c.stamp
    F8, U2, F4 = 8, 4, 7
    fields = [m.point_field("x", 0, F8), m.point_field("y", 8, F8), m.point_field("z", 16, F8),
              m.point_field("intensity", 24, F8), m.point_field("ring", 32, U2),
              m.point_field("time", 34, F4)]
    return m.cloud(_hdr(m, c.stamp, c.frame), fields, rec.tobytes(), 1, n, 40, 40 * n, False)


def write_moving_bag(base: Path, obs: ScanImageObservations, odometry: bool = True,
                     times: bool = True, odom_span: float = 0.07, as_tf: bool = False,
                     image_shift: float = 0.0, speeds: Any = None,
                     yaw_rate: float = YAW_RATE) -> Path:
    """Every camera's images, the sweeps, base -> lidar and base -> each camera (the
    nominal and the rig) on /tf_static, and the
    base's odometry at 100 Hz ``odom_span`` s either side of each forward instant (the sweep
    spans 0.05 s either side), or the same poses as ``/tf`` odom -> base_link.

    ``image_shift``: the images stamped that much later than they were taken (a camera
    clock ahead of the lidar's), the sweeps and poses as they are. ``speeds``: each stop's
    speed (default ``SPEED`` at every one) and ``yaw_rate`` the turn, as simulated."""
    m = Msgs("sqlite3")
    T_base_cam0 = T_BASE_LIDAR @ se3.inverse(obs.nominal)
    tf = [m.transform_stamped(_hdr(m, 0.0, "base_link"), obs.lidar_frame, T_BASE_LIDAR)]
    tf += [m.transform_stamped(_hdr(m, 0.0, "base_link"), cam.frame,
                               T_base_cam0 @ se3.inverse(T_cam_rig))
           for cam, T_cam_rig in zip(obs.cameras, obs.T_cam_rig, strict=True)]
    recs: list[tuple[str, str, int, Any]] = [
        ("/tf_static", "tf2_msgs/msg/TFMessage", stamp_ns(0.0), m.tf_message(tf))]
    for k, fr in enumerate(obs.frames):
        recs += camera_records(m, obs.cameras, [
            dataclasses.replace(im, stamp=im.stamp + image_shift) if image_shift else im
            for im in fr.images])
        img = fr.images[0]
        c = fr.cloud if times else dataclasses.replace(fr.cloud, time=None)
        recs.append((CLOUD, "sensor_msgs/msg/PointCloud2", stamp_ns(c.stamp),
                     timed_cloud_msg(m, fr.cloud) if times else _cloud_msg(m, c)))
        if odometry:
            # each stop somewhere else in the world; only the motion through a sweep matters
            T_world_fwd = se3.transform_from_xyz_rpy([50.0 * k, 3.0 * k, 0.0, 0, 0, 0.4 * k])
            d = np.arange(-odom_span, odom_span + 1e-9, 0.01)
            v = SPEED if speeds is None else float(speeds[k])
            for x, T in zip(d, drive_motion(d, v, yaw_rate), strict=True):
                T_world_base = T_world_fwd @ T @ se3.inverse(T_BASE_LIDAR)
                hdr = _hdr(m, img.stamp + x, "odom")
                recs.append(
                    ("/tf", "tf2_msgs/msg/TFMessage", stamp_ns(img.stamp + x),
                     m.tf_message([m.transform_stamped(hdr, "base_link", T_world_base)]))
                    if as_tf else
                    (ODOM, "nav_msgs/msg/Odometry", stamp_ns(img.stamp + x),
                     m.odometry(hdr, "base_link", T_world_base)))
    recs.sort(key=lambda r: r[2])
    return write_bag(base, m, recs)
