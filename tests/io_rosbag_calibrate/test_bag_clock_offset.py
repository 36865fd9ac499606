"""A 3D-lidar bag with odometry: the lidar's velocity at each image
(``ScanImageFrame.lidar_twist_at_image``), the reader option ``clock_offset`` (camera
stamps + offset = the lidar clock's time of the images), and ``estimate_clock_offset`` from
the command on a bag whose camera clock runs behind.

The drive of test_bag_deskew.py (4 m/s, turning left at 0.19 rad/s through every sweep), a
rig of two cameras, camera 1 firing 30 ms after camera 0, only read; and a drive at 2-8
m/s, calibrated.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from bag_calibrate_support import (
    CLOUD,
    ODOM,
    SPEED,
    YAW_RATE,
    cam_topics,
    drive_motion,
    spaced_stops,
    straight_drive_bag,
    write_moving_bag,
)

from camlidar.cli.main import main
from camlidar.data.scan_image import ScanImageObservations
from camlidar.errors import InputFormatError, InsufficientDataError
from camlidar.geometry import se3
from camlidar.io.calibration_file import load_result
from camlidar.io.rosbag_dataset import read_bag_observations
from camlidar.sim.registry import SimulatedDataset
from camlidar.sim.spinning_lidar import simulate_spinning_lidar

DELAY = 0.03  # camera 1 after camera 0, s
RIG = f"{cam_topics(0)[0]},{cam_topics(1)[0]}"


@pytest.fixture(scope="module")
def rig() -> SimulatedDataset:
    return simulate_spinning_lidar(0, scene="street", n_scans=3, cameras=2, width=414,
                                   height=125, reflectivity_noise=0.0, image_noise=0.0,
                                   speed=SPEED, yaw_rate=YAW_RATE, camera_delay=DELAY)


@pytest.fixture(scope="module")
def bags(tmp_path_factory: Any, rig: SimulatedDataset) -> dict[float, Path]:
    """Bag by clock offset ``d``: every image stamped ``d`` before it was taken (exposure
    times - d), the sweeps and the odometry as they are; 0 is the bag of test_bag_deskew."""
    root = tmp_path_factory.mktemp("clock")
    obs = spaced_stops(rig.observations)
    return {d: write_moving_bag(root / f"run{k}", obs, image_shift=-d)
            for k, d in enumerate((0.0, 0.03, -0.02))}


def _opts(**extra: Any) -> dict[str, Any]:
    # The sweeps' stamps are 50 ms before their images: 60 ms of tolerance keeps the pairing
    # off the default 50 ms's edge, while a 70 ms mismatch still finds nothing.
    return {"kind": "scan-image", "camera_topic": RIG, "lidar_topic": CLOUD,
            "sync_tolerance": 0.06, **extra}


@pytest.fixture(scope="module")
def deskewed(bags: dict[float, Path]) -> ScanImageObservations:
    return read_bag_observations(bags[0.0], _opts(odometry_topic=ODOM))


@pytest.fixture(scope="module")
def raw(bags: dict[float, Path]) -> ScanImageObservations:
    return read_bag_observations(bags[0.0], _opts())


def test_deskewed_frames_carry_the_lidar_velocity_at_each_image(
        deskewed: ScanImageObservations, raw: ScanImageObservations) -> None:
    # Camera 0 fires when the lidar faces forward: the drive's own speed and yaw rate.
    # Camera 1, 30 ms on: the same speed, pointing 0.19 * 0.03 rad to the right of the
    # lidar's x by then (drive_motion goes straight along the forward instant's x).
    a = YAW_RATE * DELAY
    want = (np.array([SPEED, 0.0, 0.0, 0.0, 0.0, YAW_RATE]),
            np.array([SPEED * np.cos(a), -SPEED * np.sin(a), 0.0, 0.0, 0.0, YAW_RATE]))
    assert len(deskewed.frames) == 3
    for f in deskewed.frames:
        tw = f.lidar_twist_at_image
        assert tw is not None and len(tw) == 2
        for got, exp in zip(tw, want, strict=True):
            # Measured 3.5e-6 m/s and 1.8e-7 rad/s (both 9e-7 of the value: the stamps).
            # Bound: the bag's stamps decode to float64 seconds near 1.7e9, resolved to
            # 2.4e-7 s, on odometry 10 ms apart: up to 2.4e-5 of the velocity, 1e-4 m/s and
            # 4.6e-6 rad/s; the step's second-order term is below 3e-7 here.
            np.testing.assert_allclose(got[:3], exp[:3], rtol=0, atol=1e-4)
            np.testing.assert_allclose(got[3:], exp[3:], rtol=0, atol=5e-6)
        # what the lidar_motion to camera 1 says, differentiated: the same poses
        assert f.T_lidar_at_image is not None
        np.testing.assert_allclose(f.T_lidar_at_image[1], se3.inverse(drive_motion(DELAY)[0]),
                                   rtol=0, atol=1e-6)
    # as recorded (no odometry): the motion is not known
    assert raw.deskew_report is None
    assert all(f.lidar_twist_at_image is None for f in raw.frames)
    # a subset keeps each camera's own twist
    sub = deskewed.subset(cameras=[1]).frames[0].lidar_twist_at_image
    assert sub is not None and np.array_equal(sub[0], deskewed.frames[0].lidar_twist_at_image[1])


@pytest.mark.parametrize("d", [0.03, -0.02])
def test_clock_offset_deskews_to_the_lidar_clock_time_of_the_images(
        bags: dict[float, Path], deskewed: ScanImageObservations, d: float) -> None:
    # Images stamped d before they were taken, read with clock_offset=d: the same pairs, and
    # the sweeps deskewed to the same instants, as the bag stamped at the exposures.
    got = read_bag_observations(bags[d], _opts(odometry_topic=ODOM, clock_offset=d))
    assert got.deskew_report.startswith("3 sweeps deskewed to their images' times with "
                                        "odometry '/odom'")
    assert (f"; camera stamps {1000 * d:+.1f} ms as the lidar's clock (clock_offset); the "
            "rig's images are up to 30.0 ms") in got.deskew_report
    assert [f.label for f in got.frames] == [f.label for f in deskewed.frames]
    # the pairing's dt: sweep stamp - (image stamp + d), as unshifted (-50 ms)
    np.testing.assert_allclose(got.sync_report.dt, deskewed.sync_report.dt, rtol=0, atol=1e-6)
    for g, f in zip(got.frames, deskewed.frames, strict=True):
        # measured identical (0.0): image stamp + d decodes to the unshifted stamp here; a
        # 1e-7 s stamp rounding would move points 20 m out by 0.4 um
        np.testing.assert_allclose(g.cloud.xyz, f.cloud.xyz, rtol=0, atol=1e-6)
        assert g.cloud.stamp == pytest.approx(g.images[0].stamp + d, abs=1e-6)
        assert g.cloud.stamp == pytest.approx(f.cloud.stamp, abs=1e-6)
        assert g.T_lidar_at_image is not None and f.T_lidar_at_image is not None
        np.testing.assert_allclose(g.T_lidar_at_image[1], f.T_lidar_at_image[1], atol=1e-9)
        assert g.lidar_twist_at_image is not None and f.lidar_twist_at_image is not None
        for a, b in zip(g.lidar_twist_at_image, f.lidar_twist_at_image, strict=True):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-6)


def test_the_offset_matters(bags: dict[float, Path], deskewed: ScanImageObservations) -> None:
    # Images stamped 30 ms early, read as stamped: deskewed 30 ms off, 26 cm measured at the
    # far points, and the twists of a lidar 30 ms earlier in the turn.
    off = read_bag_observations(bags[0.03], _opts(odometry_topic=ODOM))
    moved = max(float(np.max(np.abs(g.cloud.xyz - f.cloud.xyz)))
                for g, f in zip(off.frames, deskewed.frames, strict=True))
    assert 0.1 < moved < 0.5, moved
    # Images stamped 20 ms late: 70 ms from their sweeps, nothing pairs without the offset
    with pytest.raises(InsufficientDataError, match=r"no .* message within 0\.06 s \("):
        read_bag_observations(bags[-0.02], _opts())
    # ... and with it, without odometry only the pairing changes: the sweeps as recorded
    late = read_bag_observations(bags[-0.02], _opts(clock_offset=-0.02))
    assert late.deskew_report is None
    assert [f.label for f in late.frames] == [f.label for f in deskewed.frames]
    for g in late.frames:
        assert g.cloud.time is not None and g.lidar_twist_at_image is None
    # the wrong sign: 90 ms apart
    with pytest.raises(InsufficientDataError, match=r"within 0\.06 s of its stamp \+20\.0 ms"):
        read_bag_observations(bags[-0.02], _opts(clock_offset=0.02))


@pytest.mark.parametrize("value", ["12ms", True, float("nan"), float("inf"), 1.5, -1.01,
                                   [0.01], "0.5s"])
def test_bad_clock_offsets_are_refused(bags: dict[float, Path], value: Any) -> None:
    with pytest.raises(InputFormatError) as err:
        read_bag_observations(bags[0.0], _opts(clock_offset=value))
    msg = str(err.value)
    assert msg.startswith("option clock_offset: expected ") and "\n" not in msg, msg


def test_clock_offset_is_for_scan_image_only(bags: dict[float, Path]) -> None:
    # as frames: another kind would ignore it silently
    for kind in ("motion-lrf", "board-scan"):
        with pytest.raises(InputFormatError, match=r"option\(s\) clock_offset do not apply "
                                                   r"to .* \(they are for scan-image\)"):
            read_bag_observations(bags[0.0], {"kind": kind, "camera_topic": RIG,
                                              "lidar_topic": CLOUD, "clock_offset": 0.01})
    # a string of seconds, as from a config file, is read
    ok = read_bag_observations(bags[0.03], _opts(odometry_topic=ODOM, clock_offset="0.03"))
    assert "+30.0 ms" in ok.deskew_report


def test_estimating_an_offset_from_a_drive_at_one_speed_is_refused(
        bags: dict[float, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # The command's path: the bag's drive keeps 4 m/s and 0.19 rad/s at every image, so a
    # clock offset is one fixed transform; refused at once with one line, nothing written.
    out = tmp_path / "r.yaml"
    code = main(["calibrate", "mi", str(bags[0.03]), "estimate_clock_offset=true",
                 "--camera-topic", RIG, "--lidar-topic", CLOUD, "--odometry-topic", ODOM,
                 "--sync-tolerance", "0.06", "--data-option", "clock_offset=0.03",
                 "-o", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 1 and not out.exists()
    assert err.startswith("camlidar calibrate: error: estimate_clock_offset: the lidar moves "
                          "alike at every image") and "\n" not in err


def test_a_camera_clock_behind_is_found_from_a_bag(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # The whole path: a drive at 2-8 m/s (each stop its own speed), the sweeps in firing
    # order with Velodyne's time field, the base's odometry, every image taken 30 ms after
    # its stamp; the command deskews each sweep to its image's stamp, takes the lidar's
    # velocity from the odometry and finds the offset with the pose. Measured: 28.97 +- 2.12
    # ms, the pose within (0.34, 0.07, -0.51) cm / 0.021 deg; without the option the pose
    # is 14.4 cm off along the optical axis.
    ds, bag = straight_drive_bag(tmp_path / "run", image_delay=0.03)
    out = tmp_path / "r.yaml"
    assert main(["calibrate", "mi", str(bag), "estimate_clock_offset=true",
                 "--camera-topic", cam_topics(0)[0], "--lidar-topic", CLOUD,
                 "--odometry-topic", ODOM, "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "deskew: 10 sweeps deskewed to their images' times with odometry '/odom'" in printed
    res = load_result(out)
    offset, sigma = res.diagnostics["clock_offset_ms"], res.diagnostics["clock_offset_sigma_ms"]
    assert abs(offset - 30.0) < max(3.0 * sigma, 1.0) and sigma < 6.0
    err = se3.se3_log(res.primary.T @ se3.inverse(ds.truth.primary.T))
    assert np.linalg.norm(err[:3]) < 0.015 and np.degrees(np.linalg.norm(err[3:])) < 0.06
