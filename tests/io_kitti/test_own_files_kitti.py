"""Real data through the own-files path: KITTI drive 0005 copied as a recorder would leave it
(``lidar/<ns>.bin``, ``cam/<s>.png``, a ROS camera_info YAML), indexed by ``camlidar index``
and calibrated, against the same frames read by the KITTI raw reader."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from camlidar.cli.main import main
from camlidar.data.extrinsic import Extrinsic
from camlidar.data.result import CalibrationResult
from camlidar.geometry import se3
from camlidar.io.calibration_file import load_result, save_result
from camlidar.io.kitti import read_kitti_raw
from camlidar.io.pose_file import read_times_file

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
    cam = obs.cameras[0]
    (own / "ost.yaml").write_text(yaml.safe_dump({
        "image_width": cam.width, "image_height": cam.height,
        "camera_matrix": {"rows": 3, "cols": 3, "data": np.asarray(cam.K).reshape(-1).tolist()},
        "distortion_model": "plumb_bob",
        "distortion_coefficients": {"rows": 1, "cols": 5, "data": [0.0] * 5}}))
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
