"""A 3D-lidar bag with odometry: every sweep deskewed to its image's time from its points'
own times (``--odometry-topic`` / ``--world-frame`` for scan-image data).

The simulated car turns left at 0.19 rad/s and 4 m/s through each sweep, which moves `mi`'s
optimum about 3 cm along the optical axis (tests/methods_targetless/
test_targetless_sweep_motion.py); the bag carries the clouds with a Velodyne-style ``time``
field (float32 seconds since the header stamp) and the vehicle base's odometry at 100 Hz.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from bag_calibrate_support import (
    CAM,
    CLOUD,
    ODOM,
    SPEED,
    YAW_RATE,
    cam_topics,
    drive_motion,
    spaced_stops,
    write_moving_bag,
)

from camlidar.cli.main import main
from camlidar.geometry import se3
from camlidar.io.calibration_file import load_result
from camlidar.io.rosbag_dataset import read_bag_observations
from camlidar.sim.registry import SimulatedDataset
from camlidar.sim.spinning_lidar import simulate_spinning_lidar


@pytest.fixture(scope="module")
def turning() -> SimulatedDataset:
    return simulate_spinning_lidar(0, scene="street", n_scans=6, width=414, height=125,
                                   reflectivity_noise=0.0, image_noise=0.0,
                                   speed=SPEED, yaw_rate=YAW_RATE)


@pytest.fixture(scope="module")
def bag(tmp_path_factory: Any, turning: SimulatedDataset) -> Path:
    return write_moving_bag(tmp_path_factory.mktemp("deskew") / "run",
                            spaced_stops(turning.observations))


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
        T = drive_motion(d)
        want = np.einsum("nij,nj->ni", T[:, :3, :3], f_sim.cloud.xyz) + T[:, :3, 3]
        worst = max(worst, float(np.max(np.linalg.norm(f.cloud.xyz - want, axis=1))))
        np.testing.assert_array_equal(f_raw.cloud.xyz, f_sim.cloud.xyz)
    # measured 1.9e-6 m: 100 Hz odometry interpolated, float32 point times
    assert worst < 2e-5
    # The same poses from /tf (odom -> base_link, base_link -> lidar static): the same clouds.
    tf_bag = write_moving_bag(tmp_path / "tf", spaced_stops(turning.observations), as_tf=True)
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
    bag = write_moving_bag(tmp_path / "run", spaced_stops(turning.observations), times=False)
    out = tmp_path / "r.yaml"
    rc = main(["calibrate", "mi", str(bag), "--camera-topic", CAM, "--lidar-topic", CLOUD,
               "--odometry-topic", ODOM, "-o", str(out)])
    err = capsys.readouterr().err.strip()
    assert rc == 1 and not out.exists()
    assert len(err.splitlines()) == 1 and "sweep 0" in err and "no time field" in err, err


def test_odometry_that_misses_the_sweep_is_refused(
        tmp_path: Path, turning: SimulatedDataset, capsys: Any) -> None:
    # odometry 0.03 s either side of the forward instant: the sweep's ends are not covered
    bag = write_moving_bag(tmp_path / "run", spaced_stops(turning.observations), odom_span=0.03)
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
    bag = write_moving_bag(tmp_path / "rig", spaced_stops(rig.observations))
    topics = f"{cam_topics(0)[0]},{cam_topics(1)[0]}"
    obs = read_bag_observations(bag, _opts(camera_topic=topics, odometry_topic=ODOM))
    assert obs.deskew_report.endswith("the rig's images are up to 30.0 ms from camera 0's, "
                                      "the lidar's motion to each one's time applied per camera")
    want = se3.inverse(drive_motion(0.03)[0])  # lidar at camera 0's time -> at camera 1's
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
