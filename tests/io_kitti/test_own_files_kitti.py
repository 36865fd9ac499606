"""Real data through the own-files path: KITTI drive 0005 copied as a recorder would leave it
(``lidar/<ns>.bin``, ``cam/<s>.png``, a ROS camera_info YAML), indexed by ``camlidar index``
and calibrated, against the same frames read by the KITTI raw reader."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from own_files_support import ros_camera_info

from camlidar.cli.main import main
from camlidar.data.extrinsic import Extrinsic
from camlidar.data.result import CalibrationResult
from camlidar.data.sensors import PointCloud
from camlidar.geometry import se3
from camlidar.geometry.camera import camera_to_dict
from camlidar.io.calibration_file import load_result, save_result
from camlidar.io.dataset import load_dataset
from camlidar.io.kitti import read_kitti_raw, read_velodyne_bin
from camlidar.io.oxts import read_imu_to_velo, read_oxts_trajectory
from camlidar.io.pose_file import read_times_file, write_tum
from camlidar.io.scan_image_dataset import write_pcd_binary
from camlidar.methods.targetless import calibrate_scan_image, default_config

DRIVE = "kitti_raw_2011_09_26_drive_0005_deepak3994"
FRAMES = "0:20:2"


def test_kitti_as_own_files_calibrates_as_the_kitti_reader_does(
        shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    drive = shared_data / DRIVE
    raw = next(drive.rglob("velodyne_points")).parent
    obs = read_kitti_raw(drive, {"cameras": "2", "frames": FRAMES})
    own = tmp_path / "own"
    (own / "lidar").mkdir(parents=True)
    (own / "cam").mkdir()
    # each sensor's own clock, line k for the drive's frame k
    t_velo = read_times_file(raw / "velodyne_points" / "timestamps.txt")
    t_cam = read_times_file(raw / "image_02" / "timestamps.txt")
    for fr in obs.frames:
        # the reader's labels are the drive's frame numbers: the files copied byte for byte,
        # named as a recorder names them, the sweeps in ns and the images in s since 1970
        k = int(fr.label)
        shutil.copy(raw / "velodyne_points" / "data" / f"{k:010d}.bin",
                    own / "lidar" / f"{round(t_velo[k] * 1e9)}.bin")
        shutil.copy(raw / "image_02" / "data" / f"{k:010d}.png",
                    own / "cam" / f"{t_cam[k]:.6f}.png")
    (own / "ost.yaml").write_text(ros_camera_info(obs.cameras[0]))
    # one start for both: the KITTI reference moved 6 cm / 3 deg
    assert obs.nominal is not None
    T0 = se3.se3_exp(np.r_[0.04, -0.03, 0.03, np.radians([2.0, -1.5, 1.5])]) @ obs.nominal
    # (the reader names the camera cam2, an own camera file cam0)
    start, start_kitti = tmp_path / "start.yaml", tmp_path / "start_kitti.yaml"
    save_result(CalibrationResult("start", (Extrinsic(T0, "cam0", "lidar"),)), start)
    save_result(CalibrationResult("start", (Extrinsic(T0, obs.rig_frame, obs.lidar_frame),)),
                start_kitti)

    assert main(["index", str(own), "--clouds", "lidar/*.bin", "--images", "cam/*.png",
                 "--camera", "ost.yaml", "--init", str(start)]) == 0
    assert "10 frames, paired by the times in the file names" in capsys.readouterr().out
    out_own, out_kitti = tmp_path / "own.yaml", tmp_path / "kitti.yaml"
    assert main(["calibrate", "mi", str(own), "-o", str(out_own)]) == 0
    assert main(["calibrate", "mi", str(drive), "--data-option", "cameras=2", "--data-option",
                 f"frames={FRAMES}", "--init", str(start_kitti), "-o", str(out_kitti)]) == 0
    T_own, T_kitti = load_result(out_own).primary.T, load_result(out_kitti).primary.T
    # the same points, pixels, intrinsics and start: the same estimate, bit for bit
    assert np.array_equal(T_own, T_kitti)
    d = se3.se3_log(T_own @ se3.inverse(obs.nominal))
    assert np.degrees(np.linalg.norm(d[3:])) < 0.5 and np.linalg.norm(d[:3]) < 0.05, d


def test_kitti_deskewed_from_its_oxts_trajectory(shared_data: Path, tmp_path: Path) -> None:
    """Own files of the turning drive with each point's time (from its azimuth: the HDL-64E
    sweeps clockwise and faces forward at the velodyne stamp) and the OXTS poses as a TUM
    trajectory: every sweep deskewed exactly from the poses, against the KITTI reader's
    ``deskew=true`` (first order, from each frame's OXTS speed and yaw rate)."""
    drive = shared_data / DRIVE
    raw = next(drive.rglob("velodyne_points")).parent
    # from the second kept frame: the first sweep starts before the first OXTS packet
    opts = {"cameras": "2", "frames": "2:22:2"}
    planar = read_kitti_raw(drive, {**opts, "deskew": True})
    assert planar.nominal is not None
    t_fwd = read_times_file(raw / "velodyne_points" / "timestamps.txt")
    own = tmp_path / "own"
    (own / "lidar").mkdir(parents=True)
    write_tum(own / "oxts.tum", read_oxts_trajectory(raw))
    frames = []
    for fr in planar.frames:
        k = int(fr.label)
        c = read_velodyne_bin(raw / "velodyne_points" / "data" / f"{k:010d}.bin")
        t = t_fwd[k] - np.arctan2(c.xyz[:, 1], c.xyz[:, 0]) / (2 * np.pi) * 0.1
        write_pcd_binary(own / "lidar" / f"{k:010d}.pcd",
                         PointCloud(c.xyz, c.intensity, None, t, float(t_fwd[k])))
        frames.append({"label": fr.label, "stamp": float(t_fwd[k]),
                       "cloud": f"lidar/{k:010d}.pcd",
                       "images": [str(raw / "image_02" / "data" / f"{k:010d}.png")]})
    (own / "dataset.yaml").write_text(yaml.safe_dump({
        "camlidar_dataset": 1, "kind": "scan-image",
        "cameras": [camera_to_dict(planar.cameras[0])], "nominal": planar.nominal.tolist(),
        "point_time": "absolute", "trajectory": "oxts.tum",
        "T_body_lidar": se3.inverse(read_imu_to_velo(raw)).tolist(), "frames": frames}))
    exact = load_dataset(own).observations
    assert exact.deskew_report.startswith(  # type: ignore[attr-defined]
        "10 sweeps deskewed to their images' times with trajectory 'oxts.tum'")
    for a, b in zip(exact.frames, planar.frames, strict=True):
        d = np.linalg.norm(a.cloud.xyz - b.cloud.xyz, axis=1)
        # measured: medians 0.3-1.2 cm, 99th percentiles 2.0-9.2 cm (the points move by up
        # to 89 cm); the sweep taken anticlockwise: medians 14-27 cm. (The mounting inverted
        # would pass: the IMU sits 1.18 m from the Velodyne, turned 0.86 deg, a lever arm
        # that hardly changes a 0.1 s sweep's motion.)
        assert np.median(d) < 0.015 and np.percentile(d, 99) < 0.12, (a.label, np.median(d))
    T0 = se3.se3_exp(np.r_[0.04, -0.03, 0.03, np.radians([2.0, -1.5, 1.5])]) @ planar.nominal
    res = calibrate_scan_image(exact, "mi", default_config("mi"), CalibrationResult(
        "start", (Extrinsic(T0, exact.rig_frame, exact.lidar_frame),)), "mi")
    e = se3.se3_log(res.primary.T @ se3.inverse(planar.nominal))
    assert np.degrees(np.linalg.norm(e[3:])) < 0.5 and np.linalg.norm(e[:3]) < 0.05, e
