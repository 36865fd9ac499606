"""``camlidar calibrate METHOD BAG --camera-topic ... --lidar-topic ...`` end to end.

Simulated data goes into ROS 1 and ROS 2 bags; calibrating from the bag must give the same
result as calibrating the same data (as the bag stores it) directly, and bad bags must fail
with one line naming the topic or field and leave no result file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from bag_calibrate_support import (
    CAM,
    CLOUD,
    INFO,
    ODOM,
    SCAN,
    lrf_target_as_read,
    motion_lrf_as_read,
    scan_image_as_read,
    write_lrf_target_bag,
    write_motion_lrf_bag,
    write_scan_image_bag,
)

from camlidar.cli.main import main
from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.io import rosbag_dataset
from camlidar.io.calibration_file import load_result
from camlidar.io.rosbag_dataset import read_bag_observations
from camlidar.methods.registry import get_method, resolve_config
from camlidar.sim.registry import get_scenario
from camlidar.targets.model import target_to_dict


def _err(T: np.ndarray, T_true: np.ndarray) -> float:
    return float(np.linalg.norm(T[:3, 3] - T_true[:3, 3]))


@pytest.fixture(scope="module")
def scan_image() -> Any:
    return get_scenario("spinning-lidar").simulate(
        seed=3, n_scans=3, scene="garage", width=200, height=80, lidar="vlp16")


@pytest.fixture(scope="module")
def motion() -> Any:
    return get_scenario("motion-lrf").simulate(seed=2, steps=6, given_motions=False)


def _direct(method: str, obs: Any) -> Any:
    m = get_method(method)
    return m.calibrate(obs, resolve_config(m, {}), None).primary


@pytest.mark.parametrize(("storage", "method"), [("ros1", "mi"), ("sqlite3", "nid")])
def test_scan_image_bag_matches_direct(tmp_path: Path, scan_image: Any, storage: str,
                                       method: str, capsys: Any) -> None:
    # One extra image 1 s after the last sweep has no partner and must be reported dropped.
    last = scan_image.observations.frames[-1].cloud.stamp
    bag = write_scan_image_bag(tmp_path / "run", storage, scan_image.observations,
                               extra_image_at=last + 1.0)
    out = tmp_path / "result.yaml"
    rc = main(["calibrate", method, str(bag), "--camera-topic", CAM, "--lidar-topic", CLOUD,
               "-o", str(out)])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "sync: kept 3 camera-lidar pairs" in printed
    assert "dropped 1 camera messages: 1 no partner within tolerance" in printed
    got = load_result(out).primary
    want = _direct(method, scan_image_as_read(scan_image.observations))
    T_true = scan_image.truth.primary.T
    assert (got.parent, got.child) == (want.parent, want.child) == ("cam0", "lidar")
    np.testing.assert_array_equal(got.T, want.T)  # same data, same bits
    assert _err(got.T, T_true) <= _err(want.T, T_true) + 1e-9
    # The direct run itself improves on the 5 cm nominal start.
    assert _err(want.T, T_true) < 0.03


@pytest.mark.parametrize(("storage", "method"), [
    ("mcap", "handeye"), ("ros1", "motion-discrete"), ("sqlite3", "motion-differential"),
])
def test_motion_lrf_bag_matches_direct(tmp_path: Path, motion: Any, storage: str, method: str,
                                       capsys: Any) -> None:
    bag = write_motion_lrf_bag(tmp_path / "run", storage, motion.observations)
    config: dict[str, Any] = {}
    if method == "motion-differential":
        # It refines a guess; start 2 cm / 0.02 rad off the truth.
        guess = motion.truth.primary.xyz_rpy() + np.array([0.02, -0.02, 0.02, 0.02, 0, -0.02])
        config["initial_xyz_rpy"] = [float(v) for v in guess]
        # One start is enough that close; this checks the reader, not the search.
        config["multistart_deg"] = []
    opts = [f"{k}={v}" for k, v in config.items()]
    out = tmp_path / "result.yaml"
    rc = main(["calibrate", method, str(bag), *opts, "--camera-topic", CAM, "--lidar-topic",
               SCAN, "--odometry-topic", ODOM, "--sync-tolerance", "0.01", "-o", str(out)])
    assert rc == 0
    assert "sync: kept 6 camera-LRF pairs" in capsys.readouterr().out
    got = load_result(out).primary
    m = get_method(method)
    want = m.calibrate(motion_lrf_as_read(motion.observations), resolve_config(m, config),
                       None).primary
    np.testing.assert_array_equal(got.T, want.T)  # same data, same bits
    T_true = motion.truth.primary.T
    assert _err(got.T, T_true) <= _err(want.T, T_true) + 1e-9


def test_reader_builds_kind_from_options(tmp_path: Path, motion: Any,
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    bag = write_motion_lrf_bag(tmp_path / "run", "sqlite3", motion.observations)
    obs = read_bag_observations(bag, {"kind": "motion-lrf", "camera_topic": CAM,
                                      "odometry_topic": ODOM})
    # Without a lidar topic: images and odometry only, nothing paired.
    assert len(obs.images) == 6 and obs.scans == () and obs.sync_report is None
    assert obs.odometry.body == "lrf" and obs.camera.frame == "cam0"
    # A part of the recording (images every 1/3 s from the bag's start): the images of
    # [0.5, 1.2) s, the odometry whole.
    part = read_bag_observations(bag, {"kind": "motion-lrf", "camera_topic": CAM,
                                       "odometry_topic": ODOM, "time_range": "0.5:1.2"})
    assert [img.stamp for img in part.images] == [img.stamp for img in obs.images[2:4]]
    assert np.array_equal(part.odometry.stamps, obs.odometry.stamps)
    with pytest.raises(InputFormatError, match="kind=KIND"):
        read_bag_observations(bag, {"camera_topic": CAM})
    # A recording whose images would not fit decoded is refused before decoding them, with
    # the way out (here the budget lowered to 6 of this bag's images' bytes: 5 fit)
    one = obs.images[0].pixels.nbytes
    with monkeypatch.context() as mp:
        mp.setattr(rosbag_dataset, "MAX_DECODED_IMAGE_BYTES", 5 * one)
        with pytest.raises(InputFormatError, match=r"6 images of \d+x\d+ on '/cam0/image_raw'"
                           r" would take .* MiB decoded .*time_range=a:b"):
            read_bag_observations(bag, {"kind": "motion-lrf", "camera_topic": CAM,
                                        "odometry_topic": ODOM})
        fits = read_bag_observations(bag, {"kind": "motion-lrf", "camera_topic": CAM,
                                           "odometry_topic": ODOM, "time_range": "0.5:1.2"})
        assert len(fits.images) == 2
    with pytest.raises(InputFormatError, match="--lidar-topic"):
        read_bag_observations(bag, {"kind": "scan-image", "camera_topic": CAM})


@pytest.fixture(scope="module")
def small_bag(tmp_path_factory: Any, scan_image: Any) -> Path:
    base = tmp_path_factory.mktemp("bad") / "run"
    return write_scan_image_bag(base, "ros1", scan_image.observations)


def _fails(tmp_path: Path, bag: Path, capsys: Any, *flags: str, method: str = "mi") -> str:
    out = tmp_path / "result.yaml"
    out.unlink(missing_ok=True)
    rc = main(["calibrate", method, str(bag), *flags, "-o", str(out)])
    err = capsys.readouterr().err.strip()
    assert rc == 1
    assert not out.exists()
    assert len(err.splitlines()) == 1
    return err


def test_cloud_fields_chosen_by_name(small_bag: Path, scan_image: Any, capsys: Any,
                                     tmp_path: Path) -> None:
    # An Ouster cloud has both intensity and reflectivity: the option picks the field. Here
    # the bag's ring field read as the reflectivity shows the choice.
    opts = {"kind": "scan-image", "camera_topic": CAM, "lidar_topic": CLOUD}
    cloud = scan_image.observations.frames[0].cloud
    got = read_bag_observations(small_bag, {**opts, "intensity_field": "ring"}).frames[0].cloud
    assert np.array_equal(got.intensity, cloud.ring.astype(float))
    none = read_bag_observations(small_bag, {**opts, "ring_field": ""}).frames[0].cloud
    assert none.ring is None and np.array_equal(none.intensity, cloud.intensity)
    err = _fails(tmp_path, small_bag, capsys, "--camera-topic", CAM, "--lidar-topic", CLOUD,
                 "--data-option", "intensity_field=reflectivity")
    assert "has no field 'reflectivity' for intensity (fields: intensity, ring, x, y, z)" in err


def test_missing_topic_names_it_and_lists_available(tmp_path: Path, small_bag: Path,
                                                    capsys: Any) -> None:
    err = _fails(tmp_path, small_bag, capsys, "--camera-topic", CAM, "--lidar-topic", "/points")
    assert "no topic '/points'" in err
    assert f"{CLOUD} (sensor_msgs/msg/PointCloud2" in err


def test_wrong_message_type(tmp_path: Path, small_bag: Path, capsys: Any) -> None:
    err = _fails(tmp_path, small_bag, capsys, "--camera-topic", CAM, "--lidar-topic", CAM)
    assert f"topic {CAM!r} holds sensor_msgs/msg/Image" in err
    assert "expected sensor_msgs/msg/PointCloud2" in err


def test_missing_camera_info(tmp_path: Path, small_bag: Path, capsys: Any) -> None:
    err = _fails(tmp_path, small_bag, capsys, "--camera-topic", CAM, "--lidar-topic", CLOUD,
                 "--camera-info-topic", "/cam1/camera_info")
    assert "no topic '/cam1/camera_info'" in err


def test_zero_focal_length(tmp_path: Path, scan_image: Any, capsys: Any) -> None:
    bag = write_scan_image_bag(tmp_path / "zero", "mcap", scan_image.observations,
                               zero_focal=True)
    err = _fails(tmp_path, bag, capsys, "--camera-topic", CAM, "--lidar-topic", CLOUD)
    assert f"topic {INFO!r}" in err and "field 'k'" in err and "fx=0.0" in err


def test_bad_sync_tolerance(tmp_path: Path, small_bag: Path, capsys: Any) -> None:
    err = _fails(tmp_path, small_bag, capsys, "--camera-topic", CAM, "--lidar-topic", CLOUD,
                 "--sync-tolerance", "-1")
    assert "sync_tolerance" in err


def test_lrf_target_bag_matches_direct(tmp_path: Path, capsys: Any) -> None:
    ds = get_scenario("vtarget").simulate(seed=1, snapshots=3)
    target_file = tmp_path / "target.yaml"
    target_file.write_text(yaml.safe_dump(target_to_dict(ds.observations.target)))
    bag = write_lrf_target_bag(tmp_path / "run", "sqlite3", ds.observations)
    out = tmp_path / "result.yaml"
    rc = main(["calibrate", "vtarget", str(bag), "--camera-topic", CAM, "--lidar-topic", SCAN,
               "--target", str(target_file), "-o", str(out)])
    assert rc == 0
    assert "sync: kept 3 camera-LRF pairs" in capsys.readouterr().out
    got = load_result(out).primary
    want = _direct("vtarget", lrf_target_as_read(ds.observations))
    np.testing.assert_array_equal(got.T, want.T)  # same data, same bits
    T_true = ds.truth.primary.T
    assert _err(got.T, T_true) <= _err(want.T, T_true) + 1e-9
    assert _err(want.T, T_true) < 0.01
    # Without the target file the reader says what to give.
    err = _fails(tmp_path, bag, capsys, "--camera-topic", CAM, "--lidar-topic", SCAN,
                 method="vtarget")
    assert "--target FILE" in err


def test_odometry_of_base_link_is_moved_to_the_lrf(tmp_path: Path, motion: Any) -> None:
    T_base_lrf = se3.transform_from_xyz_rpy([0.2, -0.1, 0.3, 0.0, 0.05, 0.4])
    bag = write_motion_lrf_bag(tmp_path / "run", "mcap", motion.observations, T_base_lrf)
    obs = read_bag_observations(bag, {"kind": "motion-lrf", "camera_topic": CAM,
                                      "lidar_topic": SCAN, "odometry_topic": ODOM})
    want = motion.observations.odometry
    assert (obs.odometry.world, obs.odometry.body) == (want.world, "lrf")
    np.testing.assert_allclose(obs.odometry.T_world_body, want.T_world_body, atol=1e-12)
    # Without the /tf_static link the reader cannot relate the two frames.
    bare = write_motion_lrf_bag(tmp_path / "bare", "sqlite3", motion.observations, T_base_lrf,
                                link=False)
    with pytest.raises(InputFormatError, match=r"'base_link'.*does not link"):
        read_bag_observations(bare, {"kind": "motion-lrf", "camera_topic": CAM,
                                     "lidar_topic": SCAN, "odometry_topic": ODOM})


def test_truncated_bag(tmp_path: Path, small_bag: Path, capsys: Any) -> None:
    cut = tmp_path / "cut.bag"
    data = small_bag.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    err = _fails(tmp_path, cut, capsys, "--camera-topic", CAM, "--lidar-topic", CLOUD)
    assert "cut.bag" in err and ("truncated" in err or "corrupt" in err)
