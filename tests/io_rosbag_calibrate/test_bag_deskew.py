"""A 3D-lidar bag with odometry: every sweep deskewed to its image's time from its points'
own times (``--odometry-topic`` / ``--world-frame`` for scan-image data).

The simulated car turns left at 0.19 rad/s and 4 m/s through each sweep, which moves `mi`'s
optimum about 3 cm along the optical axis (tests/methods_targetless/
test_targetless_sweep_motion.py); the bag carries the clouds with a Velodyne-style ``time``
field (float32 seconds since the header stamp) and the vehicle base's odometry at 100 Hz.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from bag_calibrate_support import (
    CAM,
    CLOUD,
    ODOM,
    _hdr,
    cam_topics,
    camera_records,
    stamp_ns,
)
from bag_calibrate_support import _cloud_msg as plain_cloud_msg
from rosbag_test_writers import Msgs, write_bag

from camlidar.cli.main import main
from camlidar.data.scan_image import ScanImageObservations
from camlidar.data.sensors import PointCloud
from camlidar.geometry import se3
from camlidar.io.calibration_file import load_result
from camlidar.io.rosbag_dataset import read_bag_observations
from camlidar.sim.registry import SimulatedDataset
from camlidar.sim.spinning_lidar import simulate_spinning_lidar

SPEED, YAW_RATE = 4.0, 0.19
GAP = 1.0  # seconds between the simulated stops in the bag (their sweeps must not overlap)
T_BASE_LIDAR = se3.transform_from_xyz_rpy([0.8, 0.0, 1.7, 0.0, 0.0, 0.02])


def _motion(d: np.ndarray | float) -> np.ndarray:
    """(M, 4, 4) the lidar's pose ``d`` seconds after the forward instant, in its pose then."""
    ds = np.atleast_1d(np.asarray(d, dtype=np.float64))
    c, s = np.cos(YAW_RATE * ds), np.sin(YAW_RATE * ds)
    T = np.zeros((ds.size, 4, 4))
    T[:, 0, 0], T[:, 0, 1], T[:, 1, 0], T[:, 1, 1] = c, -s, s, c
    T[:, 2, 2] = T[:, 3, 3] = 1.0
    T[:, 0, 3] = SPEED * ds
    return T


@pytest.fixture(scope="module")
def turning() -> SimulatedDataset:
    return simulate_spinning_lidar(0, scene="street", n_scans=6, width=414, height=125,
                                   reflectivity_noise=0.0, image_noise=0.0,
                                   speed=SPEED, yaw_rate=YAW_RATE)


def _spaced(obs: ScanImageObservations) -> ScanImageObservations:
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


def _cloud_msg(m: Msgs, c: PointCloud) -> Any:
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


def _write(base: Path, obs: ScanImageObservations, odometry: bool = True,
           times: bool = True, odom_span: float = 0.07, as_tf: bool = False) -> Path:
    """Every camera's images, the sweeps, base -> lidar and base -> each camera (the
    nominal and the rig) on /tf_static, and the
    base's odometry at 100 Hz ``odom_span`` s either side of each forward instant (the sweep
    spans 0.05 s either side), or the same poses as ``/tf`` odom -> base_link."""
    m = Msgs("sqlite3")
    T_base_cam0 = T_BASE_LIDAR @ se3.inverse(obs.nominal)
    tf = [m.transform_stamped(_hdr(m, 0.0, "base_link"), obs.lidar_frame, T_BASE_LIDAR)]
    tf += [m.transform_stamped(_hdr(m, 0.0, "base_link"), cam.frame,
                               T_base_cam0 @ se3.inverse(T_cam_rig))
           for cam, T_cam_rig in zip(obs.cameras, obs.T_cam_rig, strict=True)]
    recs: list[tuple[str, str, int, Any]] = [
        ("/tf_static", "tf2_msgs/msg/TFMessage", stamp_ns(0.0), m.tf_message(tf))]
    for k, fr in enumerate(obs.frames):
        recs += camera_records(m, obs.cameras, fr.images)
        img = fr.images[0]
        c = fr.cloud if times else dataclasses.replace(fr.cloud, time=None)
        recs.append((CLOUD, "sensor_msgs/msg/PointCloud2", stamp_ns(c.stamp),
                     _cloud_msg(m, fr.cloud) if times else plain_cloud_msg(m, c)))
        if odometry:
            # each stop somewhere else in the world; only the motion through a sweep matters
            T_world_fwd = se3.transform_from_xyz_rpy([50.0 * k, 3.0 * k, 0.0, 0, 0, 0.4 * k])
            d = np.arange(-odom_span, odom_span + 1e-9, 0.01)
            for x, T in zip(d, _motion(d), strict=True):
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


@pytest.fixture(scope="module")
def bag(tmp_path_factory: Any, turning: SimulatedDataset) -> Path:
    return _write(tmp_path_factory.mktemp("deskew") / "run", _spaced(turning.observations))


def _opts(**extra: Any) -> dict[str, Any]:
    return {"kind": "scan-image", "camera_topic": CAM, "lidar_topic": CLOUD, **extra}


def test_sweeps_become_snapshots_at_the_image_time(
        tmp_path: Path, bag: Path, turning: SimulatedDataset) -> None:
    obs = read_bag_observations(bag, _opts(odometry_topic=ODOM))
    raw = read_bag_observations(bag, _opts())
    assert raw.deskew_report is None
    assert obs.deskew_report.startswith("6 sweeps deskewed to their images' times with "
                                        "odometry '/odom'")
    worst = 0.0
    for f, f_raw, f_sim in zip(obs.frames, raw.frames, turning.observations.frames,
                               strict=True):
        assert f_raw.cloud.time is not None and f.cloud.time is None
        assert f.cloud.stamp == f.images[0].stamp
        # Exact: each point from its firing pose into the pose at the forward instant, where
        # the simulator renders the images (the sim's own float64 times, not the bag's).
        d = f_sim.cloud.time - f_sim.images[0].stamp
        T = _motion(d)
        want = np.einsum("nij,nj->ni", T[:, :3, :3], f_sim.cloud.xyz) + T[:, :3, 3]
        worst = max(worst, float(np.max(np.linalg.norm(f.cloud.xyz - want, axis=1))))
        np.testing.assert_array_equal(f_raw.cloud.xyz, f_sim.cloud.xyz)
    # measured 1.9e-6 m: 100 Hz odometry interpolated, float32 point times
    assert worst < 2e-5
    # The same poses from /tf (odom -> base_link, base_link -> lidar static): the same clouds.
    tf_bag = _write(tmp_path / "tf", _spaced(turning.observations), as_tf=True)
    via_tf = read_bag_observations(tf_bag, _opts(world_frame="odom"))
    assert via_tf.deskew_report.startswith("6 sweeps deskewed to their images' times with "
                                           "/tf poses in 'odom'")
    for f, g in zip(obs.frames, via_tf.frames, strict=True):
        np.testing.assert_allclose(g.cloud.xyz, f.cloud.xyz, rtol=0, atol=1e-9)
    # half a revolution's turn (0.0095 rad) moves the farthest points most: 47.1 cm measured
    shift = float(obs.deskew_report.split("up to ")[1].split(" cm")[0])
    assert 20.0 < shift < 100.0


def test_calibration_from_the_deskewed_bag_is_back_at_the_truth(
        tmp_path: Path, bag: Path, turning: SimulatedDataset, capsys: Any) -> None:
    out = tmp_path / "r.yaml"
    rc = main(["calibrate", "mi", str(bag), "--camera-topic", CAM, "--lidar-topic", CLOUD,
               "--odometry-topic", ODOM, "-o", str(out)])
    assert rc == 0
    assert "deskew: 6 sweeps deskewed" in capsys.readouterr().out
    xi = se3.se3_log(load_result(out).primary.T @ se3.inverse(turning.truth.primary.T))
    # measured from the bag's 5 cm / 2 deg nominal: rho (-0.26, -0.12, -0.03) cm, phi
    # (-0.006, +0.010, -0.005) deg; the same bag without --odometry-topic ends at rho
    # (+1.34, -1.26, -3.19) cm, phi (-0.044, +0.003, +0.062) deg
    assert np.all(np.abs(xi[:3]) < 5e-3) and np.all(np.abs(np.degrees(xi[3:])) < 0.02), xi


def test_a_cloud_without_point_times_cannot_be_deskewed(
        tmp_path: Path, turning: SimulatedDataset, capsys: Any) -> None:
    bag = _write(tmp_path / "run", _spaced(turning.observations), times=False)
    out = tmp_path / "r.yaml"
    rc = main(["calibrate", "mi", str(bag), "--camera-topic", CAM, "--lidar-topic", CLOUD,
               "--odometry-topic", ODOM, "-o", str(out)])
    err = capsys.readouterr().err.strip()
    assert rc == 1 and not out.exists()
    assert len(err.splitlines()) == 1 and "sweep 0" in err and "no time field" in err, err


def test_odometry_that_misses_the_sweep_is_refused(
        tmp_path: Path, turning: SimulatedDataset, capsys: Any) -> None:
    # odometry 0.03 s either side of the forward instant: the sweep's ends are not covered
    bag = _write(tmp_path / "run", _spaced(turning.observations), odom_span=0.03)
    out = tmp_path / "r.yaml"
    rc = main(["calibrate", "mi", str(bag), "--camera-topic", CAM, "--lidar-topic", CLOUD,
               "--odometry-topic", ODOM, "-o", str(out)])
    err = capsys.readouterr().err.strip()
    assert rc == 1 and not out.exists()
    assert "sweep 0" in err and "outside the trajectory" in err and "extrapolated" in err, err


def test_a_rig_camera_that_fires_later_gets_the_lidar_motion_to_its_image(
        tmp_path: Path, capsys: Any) -> None:
    # Camera 1 takes its image 30 ms after camera 0's, from 12 cm further along the turn.
    rig = simulate_spinning_lidar(0, scene="street", n_scans=6, cameras=2, width=414,
                                  height=125, reflectivity_noise=0.0, image_noise=0.0,
                                  speed=SPEED, yaw_rate=YAW_RATE, camera_delay=0.03)
    bag = _write(tmp_path / "rig", _spaced(rig.observations))
    topics = f"{cam_topics(0)[0]},{cam_topics(1)[0]}"
    obs = read_bag_observations(bag, _opts(camera_topic=topics, odometry_topic=ODOM))
    assert obs.deskew_report.endswith("the rig's images are up to 30.0 ms from camera 0's, "
                                      "the lidar's motion to each one's time applied per camera")
    want = se3.inverse(_motion(0.03)[0])  # lidar at camera 0's time -> at camera 1's
    for f in obs.frames:
        assert f.T_lidar_at_image is not None
        assert np.array_equal(f.T_lidar_at_image[0], np.eye(4))
        np.testing.assert_allclose(f.T_lidar_at_image[1], want, rtol=0, atol=1e-6)
    # what overlays and reports draw for camera 1: the points at its own image time
    f0 = obs.frames[0]
    assert f0.T_lidar_at_image is not None
    views = obs.laser_views()
    assert np.array_equal(views[0].P_sensor, f0.cloud.xyz)
    assert np.array_equal(views[1].P_sensor,
                          se3.transform_points(f0.T_lidar_at_image[1], f0.cloud.xyz))
    out = tmp_path / "r.yaml"
    rc = main(["calibrate", "mi", str(bag), "--camera-topic", topics, "--lidar-topic", CLOUD,
               "--odometry-topic", ODOM, "-o", str(out)])
    assert rc == 0
    capsys.readouterr()
    xi = se3.se3_log(load_result(out).primary.T @ se3.inverse(rig.truth.primary.T))
    # measured: rho (-0.47, -0.01, -0.02) cm, phi (+0.000, +0.017, -0.008) deg; the same
    # sweeps with every image taken as at camera 0's time (T_lidar_at_image dropped) end at
    # rho (-0.02, -0.21, -7.63) cm, phi (-0.000, +0.198, +0.009) deg
    assert np.all(np.abs(xi[:3]) < 1e-2) and np.all(np.abs(np.degrees(xi[3:])) < 0.05), xi
