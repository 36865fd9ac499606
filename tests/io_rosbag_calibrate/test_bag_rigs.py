"""Camera rigs and push-broom drives from ROS bags: several camera topics, mounting on
/tf_static, vehicle poses from Odometry or from /tf."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from bag_calibrate_support import (
    CLOUD,
    ODOM,
    SCAN,
    cam_topics,
    decoded,
    write_pushbroom_bag,
    write_rig_scan_image_bag,
)

from camlidar.cli.main import main
from camlidar.errors import InputFormatError
from camlidar.eval.errors import compare_results
from camlidar.io import rosbag_dataset
from camlidar.io.calibration_file import load_result
from camlidar.io.rosbag_dataset import read_bag_observations
from camlidar.methods.registry import get_method, resolve_config
from camlidar.sim.registry import get_scenario

RIG_TOPICS = f"{cam_topics(0)[0]},{cam_topics(1)[0]}"


@pytest.fixture(scope="module")
def stereo() -> Any:
    return get_scenario("spinning-lidar").simulate(
        seed=3, n_scans=3, scene="garage", width=200, height=80, lidar="vlp16", cameras=2)


@pytest.fixture(scope="module")
def drive() -> Any:
    sc = get_scenario("pushbroom-rig")
    return sc.simulate(seed=0, **sc.quick)


def test_stereo_rig_from_a_bag(tmp_path: Path, stereo: Any, capsys: Any) -> None:
    obs0 = stereo.observations
    last = obs0.frames[-1].cloud.stamp
    bag = write_rig_scan_image_bag(tmp_path / "run", "mcap", obs0, extra_image_at=last + 1.0)
    obs = read_bag_observations(bag, {"kind": "scan-image", "camera_topic": RIG_TOPICS,
                                      "lidar_topic": CLOUD})
    assert [c.frame for c in obs.cameras] == [c.frame for c in obs0.cameras]
    np.testing.assert_allclose(obs.T_cam_rig[1], obs0.T_cam_rig[1], atol=1e-12)
    assert len(obs.frames) == 3
    for got, want in zip(obs.frames, obs0.frames, strict=True):
        for gi, wi in zip(got.images, want.images, strict=True):
            np.testing.assert_array_equal(gi.pixels, wi.pixels)
            assert gi.stamp == decoded(wi.stamp)
    # Camera 1's extra image has no camera-0 partner: reported, not used.
    assert [r.kept for r in obs.sync_reports] == [3, 3]
    assert sum(obs.sync_reports[1].counts("b").values()) == 1

    out = tmp_path / "result.yaml"
    assert main(["calibrate", "mi", str(bag), "--camera-topic", RIG_TOPICS, "--lidar-topic",
                 CLOUD, "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "sync: kept 3 cam0-lidar pairs" in printed
    assert "sync: kept 3 cam0-cam1 pairs" in printed
    result = load_result(out)
    assert [(e.parent, e.child) for e in result.extrinsics] == [("cam0", "lidar"),
                                                                ("cam1", "lidar")]
    # Both cameras' images in one MI: each extrinsic within 3 cm of the truth (from 5 cm).
    errs = compare_results(result, stereo.truth)
    assert len(errs) == 2 and max(e.translation_m for e in errs) < 0.03


def test_rig_without_mounting_is_refused(tmp_path: Path, stereo: Any, capsys: Any) -> None:
    bag = write_rig_scan_image_bag(tmp_path / "run", "ros1", stereo.observations, link=False)
    out = tmp_path / "result.yaml"
    assert main(["calibrate", "mi", str(bag), "--camera-topic", RIG_TOPICS, "--lidar-topic",
                 CLOUD, "-o", str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert ("/tf_static does not link camera 'cam1' to 'cam0', and the CameraInfo messages "
            "carry no stereo rectification" in err)
    assert len(err.splitlines()) == 1 and not out.exists()


@pytest.mark.parametrize("storage", ["ros1", "mcap"])
def test_stereo_rig_from_the_camera_info_rectification(tmp_path: Path, stereo: Any,
                                                       storage: str, capsys: Any) -> None:
    """A stereo driver's CameraInfo (R, P of one stereo calibration) place the pair when
    /tf_static does not link the cameras: the rig exact, the read notes say so, and the
    rig calibrates as from the transforms."""
    obs0 = stereo.observations
    bag = write_rig_scan_image_bag(tmp_path / "run", storage, obs0, link=False, rectified=True)
    opts = {"kind": "scan-image", "camera_topic": RIG_TOPICS, "lidar_topic": CLOUD}
    obs = read_bag_observations(bag, opts)
    np.testing.assert_allclose(obs.T_cam_rig[1], obs0.T_cam_rig[1], rtol=0, atol=1e-12)
    baseline = 100 * np.linalg.norm(obs0.T_cam_rig[1][:3, 3])
    assert obs.rig_report == (
        "cameras placed by their CameraInfo's stereo rectification (R, P): "
        f"cam1 {baseline:.1f} cm from cam0 (/tf_static does not link camera 'cam1' to 'cam0')")
    # With the link on /tf_static as well, the transforms place the pair and no note is made.
    linked = write_rig_scan_image_bag(tmp_path / "linked", storage, obs0, rectified=True)
    assert read_bag_observations(linked, opts).rig_report is None

    out = tmp_path / "result.yaml"
    assert main(["calibrate", "mi", str(bag), "--camera-topic", RIG_TOPICS, "--lidar-topic",
                 CLOUD, "-o", str(out)]) == 0
    assert f"  rig: {obs.rig_report}" in capsys.readouterr().out.splitlines()
    errs = compare_results(load_result(out), stereo.truth)
    assert len(errs) == 2 and max(e.translation_m for e in errs) < 0.03


def test_stereo_rectification_out_of_turn_is_refused(tmp_path: Path, stereo: Any,
                                                     capsys: Any) -> None:
    """The right camera's CameraInfo named first: refused by name, nothing written."""
    bag = write_rig_scan_image_bag(tmp_path / "run", "sqlite3", stereo.observations,
                                   link=False, rectified=True)
    out = tmp_path / "result.yaml"
    swapped = f"{cam_topics(1)[1]},{cam_topics(0)[1]}"
    assert main(["calibrate", "mi", str(bag), "--camera-topic", RIG_TOPICS, "--lidar-topic",
                 CLOUD, "--camera-info-topic", swapped, "-o", str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and not out.exists()
    assert ("topic '/cam1/camera_info': CameraInfo: P of camera 0 has a translation" in err
            and "give the reference (left) camera first" in err)


def test_pushbroom_rig_placed_by_the_camera_info_rectification(tmp_path: Path,
                                                               drive: Any) -> None:
    """Only camera 0 mounted on /tf_static: camera 1's mounting on the base is its stereo
    rectification's transform from camera 0 composed with camera 0's."""
    obs0 = drive.observations
    bag = write_pushbroom_bag(tmp_path / "run", "mcap", obs0, rectified=True)
    obs = read_bag_observations(bag, {"kind": "pushbroom-rig", "camera_topic": RIG_TOPICS,
                                      "lidar_topic": SCAN, "odometry_topic": ODOM})
    for a, b in zip(obs.T_cam_base, obs0.T_cam_base, strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    assert obs.rig_report.startswith("cameras placed by their CameraInfo's stereo "
                                     "rectification (R, P): cam1 24.0 cm from cam0 ")
    assert obs.rig_report.endswith("(/tf_static does not link camera 'cam1' to 'base')")


def test_pushbroom_drive_from_a_bag(tmp_path: Path, drive: Any, capsys: Any) -> None:
    obs0 = drive.observations
    bag = write_pushbroom_bag(tmp_path / "run", "sqlite3", obs0)
    opts = {"kind": "pushbroom-rig", "camera_topic": RIG_TOPICS, "lidar_topic": SCAN,
            "odometry_topic": ODOM}
    obs = read_bag_observations(bag, opts)
    d, d0 = obs.drives[0], obs0.drives[0]
    assert obs.rig.rig_frame == "base" and obs.lrf_frame == obs0.lrf_frame
    for a, b in zip(obs.T_cam_base, obs0.T_cam_base, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-12)
    np.testing.assert_allclose(d.trajectory.T_world_body, d0.trajectory.T_world_body,
                               atol=1e-12)
    assert [len(s) for s in d.images] == [len(s) for s in d0.images]
    np.testing.assert_array_equal(d.images[1][2].pixels, d0.images[1][2].pixels)
    assert len(d.scans) == len(d0.scans)
    s, s0 = d.scans[5], d0.scans[5]
    np.testing.assert_array_equal(s.ranges, np.asarray(s0.ranges, np.float32))
    # Beam times from time_increment; float64 seconds at today's epoch resolve ~0.24 us.
    np.testing.assert_allclose(s.point_times - s.stamp, s0.point_times - s0.stamp, atol=3e-7)

    # From the bag through the CLI, the same bits as calibrating what the reader returns.
    m = get_method("pushbroom")
    config = {**m.demo_config, "covariance": False}
    out = tmp_path / "result.yaml"
    words = [f"{k}={v}" for k, v in config.items() if k != "init_xyz_rpy"]
    words.append("init_xyz_rpy=" + str(list(config["init_xyz_rpy"])).replace(" ", ""))
    assert main(["calibrate", "pushbroom", str(bag), *words, "--camera-topic", RIG_TOPICS,
                 "--lidar-topic", SCAN, "--odometry-topic", ODOM, "-o", str(out)]) == 0
    got = load_result(out)
    want = m.calibrate(obs, resolve_config(m, config), None)
    for g, w in zip(got.extrinsics, want.extrinsics, strict=True):
        np.testing.assert_array_equal(g.T, w.T)
    # Started 3 cm / 0.9 deg off: the calibration from the bag improves on that.
    assert max(e.translation_m for e in compare_results(got, drive.truth)) < 0.03


def test_a_pushbroom_drive_too_long_to_decode_is_refused(tmp_path: Path, drive: Any,
                                                        monkeypatch: Any) -> None:
    # every camera's images count: the budget just under this bag's two topics' images
    obs0 = drive.observations
    bag = write_pushbroom_bag(tmp_path / "run", "sqlite3", obs0)
    d0 = obs0.drives[0]
    total = sum(img.pixels.nbytes for shot in d0.images for img in shot)
    monkeypatch.setattr(rosbag_dataset, "MAX_DECODED_IMAGE_BYTES", total - 1)
    opts = {"kind": "pushbroom-rig", "camera_topic": RIG_TOPICS, "lidar_topic": SCAN,
            "odometry_topic": ODOM}
    with pytest.raises(InputFormatError, match=rf"{len(d0.images[0])} images of .*, "
                                               rf"{len(d0.images[1])} images of .* MiB decoded"):
        read_bag_observations(bag, opts)
    monkeypatch.setattr(rosbag_dataset, "MAX_DECODED_IMAGE_BYTES", total)
    assert len(read_bag_observations(bag, opts).drives[0].images[1]) == len(d0.images[1])


def test_pushbroom_poses_from_tf(tmp_path: Path, drive: Any) -> None:
    obs0 = drive.observations
    bag = write_pushbroom_bag(tmp_path / "run", "ros1", obs0, odometry=False)
    base = {"kind": "pushbroom-rig", "camera_topic": RIG_TOPICS, "lidar_topic": SCAN}
    obs = read_bag_observations(bag, {**base, "world_frame": "world", "base_frame": "base"})
    np.testing.assert_allclose(obs.drives[0].trajectory.T_world_body,
                               obs0.drives[0].trajectory.T_world_body, atol=1e-12)
    from camlidar.errors import InputFormatError

    with pytest.raises(InputFormatError, match="--odometry-topic, --world-frame"):
        read_bag_observations(bag, base)


def test_motion_lrf_trajectory_from_tf_chain(tmp_path: Path, drive: Any) -> None:
    # The LRF's poses: world -> base on /tf, base -> lrf on /tf_static, chained.
    obs0 = drive.observations
    T_base_lrf = drive.truth.primary.T  # any fixed mounting will do; reuse a valid one
    bag = write_pushbroom_bag(tmp_path / "run", "mcap", obs0, odometry=False,
                              T_base_lrf=T_base_lrf)
    obs = read_bag_observations(bag, {"kind": "motion-lrf", "camera_topic": cam_topics(0)[0],
                                      "lidar_topic": SCAN, "world_frame": "world"})
    traj0 = obs0.drives[0].trajectory
    assert obs.odometry is not None and obs.odometry.body == obs0.lrf_frame
    np.testing.assert_allclose(obs.odometry.T_world_body, traj0.T_world_body @ T_base_lrf,
                               atol=1e-12)


def test_checkerboard_3d_from_a_bag(tmp_path: Path, shared_data: Path, capsys: Any) -> None:
    # The 15 CMU LCCT views (real data) recorded into a bag give the same bits as the folder.
    from bag_calibrate_support import CAM, write_board_scan_bag

    from camlidar.io.dataset import load_dataset

    lcct = load_dataset(shared_data / "cmu_lcct_zhixy").observations
    bag = write_board_scan_bag(tmp_path / "run", "ros1", lcct)
    target = tmp_path / "board.yaml"
    b = lcct.board
    target.write_text(f"kind: checkerboard\nrows: {b.rows}\ncols: {b.cols}\n"
                      f"square: {b.square}\nmargin: 0.03\n", encoding="utf-8")
    out = tmp_path / "result.yaml"
    assert main(["calibrate", "checkerboard-3d", str(bag), "--camera-topic", CAM,
                 "--lidar-topic", CLOUD, "--target", str(target), "-o", str(out)]) == 0
    assert "sync: kept 15 camera-lidar pairs" in capsys.readouterr().out
    m = get_method("checkerboard-3d")
    want = m.calibrate(lcct, resolve_config(m, {}), None).primary
    np.testing.assert_array_equal(load_result(out).primary.T, want.T)


def test_options_of_another_kind_are_refused(tmp_path: Path, drive: Any) -> None:
    from camlidar.errors import InputFormatError

    bag = write_pushbroom_bag(tmp_path / "run", "ros1", drive.observations)
    with pytest.raises(InputFormatError, match="trajectory do not apply to motion-lrf"):
        read_bag_observations(bag, {"kind": "motion-lrf", "camera_topic": cam_topics(0)[0],
                                    "lidar_topic": SCAN, "trajectory": "poses.txt"})
    with pytest.raises(InputFormatError, match="sync_tolerance do not apply to pushbroom-rig"):
        read_bag_observations(bag, {"kind": "pushbroom-rig", "camera_topic": RIG_TOPICS,
                                    "lidar_topic": SCAN, "odometry_topic": ODOM,
                                    "sync_tolerance": 0.01})


def test_pushbroom_starts_from_the_mounting_on_tf_static(tmp_path: Path, drive: Any) -> None:
    # /tf_static holds a design mounting base -> lrf 3 cm / 1 deg off: calibrating without
    # --init starts there, and improves on it.
    from camlidar.geometry import se3

    obs0 = drive.observations
    T_c0_lrf = se3.se3_exp(np.array([0.03, 0.0, 0.0, 0.0, 0.0, np.radians(1.0)])) \
        @ drive.truth.get("cam0", obs0.lrf_frame).T
    T_base_lrf = se3.inverse(obs0.T_cam_base[0]) @ T_c0_lrf
    bag = write_pushbroom_bag(tmp_path / "run", "ros1", obs0, T_base_lrf=T_base_lrf)
    obs = read_bag_observations(bag, {"kind": "pushbroom-rig", "camera_topic": RIG_TOPICS,
                                      "lidar_topic": SCAN, "odometry_topic": ODOM})
    assert obs.nominal is not None and "/tf_static" in obs.nominal_source
    np.testing.assert_allclose(obs.nominal, T_c0_lrf, atol=1e-12)
    m = get_method("pushbroom")
    cfg = {k: v for k, v in m.demo_config.items() if k != "init_xyz_rpy"}
    result = m.calibrate(obs, resolve_config(m, {**cfg, "covariance": False}), None)
    assert "nominal" in str(result.diagnostics["start"])
    assert max(e.translation_m for e in compare_results(result, drive.truth)) < 0.03
