"""KITTI readers: calibration conventions against the devkit projection, layouts, bad files."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.io.dataset import load_dataset
from camlidar.io.frame_selection import select_frames
from camlidar.io.kitti import (
    find_raw_drive,
    oxts_lidar_twist,
    parse_index_list,
    read_imu_to_velo,
    read_kitti_object,
    read_kitti_raw,
    read_object_calibration,
    read_raw_calibration,
    read_velodyne_bin,
)

RAW5 = "kitti_raw_2011_09_26_drive_0005_deepak3994"
RAW48 = "kitti_raw_2011_09_26_drive_0048_emmetz"
OBJ = "kitti_object_kuixu"


def _devkit_uv(P_rect, R_rect, T_cam0_velo, X):
    R4 = np.eye(4)
    R4[:3, :3] = R_rect
    h = (P_rect @ R4 @ T_cam0_velo @ np.c_[X, np.ones(len(X))].T).T
    return h[:, :2] / h[:, 2:]


@pytest.mark.parametrize("which", [RAW5, RAW48])
def test_raw_extrinsic_reproduces_devkit_projection(shared_data: Path, which: str) -> None:
    calib = read_raw_calibration(find_raw_drive(shared_data / which))
    X = read_velodyne_bin(
        next((find_raw_drive(shared_data / which) / "velodyne_points" / "data").glob("*.bin"))
    ).xyz
    for i in (2, 3):
        T = calib.T_cam_velo(i)
        K = calib.K(i)
        # K @ T[:3] is the devkit's P_rect_0i @ R_rect_00 @ Tr_velo_to_cam, entry by entry.
        R4 = np.eye(4)
        R4[:3, :3] = calib.R_rect_00
        M = calib.P_rect[i] @ R4 @ calib.T_cam0_velo
        assert np.max(np.abs(K @ T[:3] - M)) < 1e-9 * np.max(np.abs(M))
        Pc = se3.transform_points(T, X)
        front = Pc[:, 2] > 1.0
        cam = calib.camera(i, 1242, 375)
        uv = cam.project(Pc[front])
        uv_ref = _devkit_uv(calib.P_rect[i], calib.R_rect_00, calib.T_cam0_velo, X[front])
        assert np.max(np.abs(uv - uv_ref)) < 1e-6  # pixels, over ~60k points


def test_raw_stereo_is_pure_baseline(shared_data: Path) -> None:
    obs = read_kitti_raw(shared_data / RAW48, {"cameras": "2,3"})
    T32 = obs.T_cam_rig[1]
    assert se3.rotation_angle(T32[:3, :3]) < 1e-9
    assert abs(np.linalg.norm(T32[:3, 3]) - 0.533) < 0.002
    assert T32[0, 3] < 0  # camera 3 is to the right: cam2 points have smaller x in cam3
    assert abs(T32[1, 3]) < 0.01 and abs(T32[2, 3]) < 0.01
    assert [c.frame for c in obs.cameras] == ["cam2", "cam3"]
    assert len(obs.frames) == 3 and obs.frames[0].images[1].frame == "cam3"


def test_raw_calib_inside_drive_and_in_parent(shared_data: Path, tmp_path: Path) -> None:
    # Drive 0005 keeps its calib files inside the drive folder.
    obs5 = read_kitti_raw(shared_data / RAW5, {"frames": "0:2"})
    assert len(obs5.frames) == 2 and len(obs5.frames[0].cloud) > 100_000
    assert obs5.frames[0].cloud.intensity is not None
    # Official layout: date folder holds the calib files, the drive folder the data.
    src = find_raw_drive(shared_data / RAW5)
    date = tmp_path / "2011_09_26"
    drive = date / "2011_09_26_drive_0005_sync"
    for sub in ("velodyne_points/data", "image_02/data"):
        (drive / sub).mkdir(parents=True)
    stem = "0000000000"
    shutil.copy(src / "velodyne_points" / "data" / f"{stem}.bin", drive / "velodyne_points/data")
    shutil.copy(src / "image_02" / "data" / f"{stem}.png", drive / "image_02/data")
    for name in ("calib_cam_to_cam.txt", "calib_velo_to_cam.txt"):
        shutil.copy(src / name, date / name)
    ds = load_dataset(date)  # found one level down, calib taken from the parent
    assert ds.kind == "scan-image"
    assert np.allclose(ds.observations.nominal, obs5.nominal, atol=1e-12)
    (date / "calib_velo_to_cam.txt").unlink()
    with pytest.raises(InputFormatError, match="calib_cam_to_cam"):
        read_kitti_raw(drive)



def test_non_finite_calibration_fields_are_named(shared_data: Path, tmp_path: Path) -> None:
    # A NaN in a field is said as such (it was called a missing field before).
    src = find_raw_drive(shared_data / RAW5)
    for name, key, bad, words in (
            ("calib_velo_to_cam.txt", "R", "nan 0 0 0 1 0 0 0 1", "'R' holds NaN or infinity"),
            ("calib_cam_to_cam.txt", "S_rect_02", "nan 375", "'S_rect_02' is no image size")):
        drive = tmp_path / name / key
        drive.mkdir(parents=True)
        for f in ("calib_cam_to_cam.txt", "calib_velo_to_cam.txt"):
            shutil.copy(src / f, drive / f)
        lines = (drive / name).read_text().splitlines()
        (drive / name).write_text("\n".join(
            f"{key}: {bad}" if ln.startswith(f"{key}:") else ln for ln in lines) + "\n")
        with pytest.raises(InputFormatError, match=words):
            read_raw_calibration(drive)


def test_max_frames_spreads_over_the_selection(shared_data: Path) -> None:
    # Drive 0005 holds every 7th frame of the drive: 22 frames, stems 0, 7, ..., 147.
    obs = read_kitti_raw(shared_data / RAW5, {"max_frames": 10})
    stems = [int(f.label) for f in obs.frames]
    assert stems == [7 * i for i in (0, 2, 5, 7, 9, 12, 14, 16, 19, 21)]
    picked = read_kitti_raw(shared_data / RAW5, {"frames": "4:10", "max_frames": 2})
    assert [int(f.label) for f in picked.frames] == [28, 63]  # first and last of 4..9
    few = read_kitti_raw(shared_data / RAW5, {"frames": "0:3", "max_frames": 5})
    assert len(few.frames) == 3  # fewer selected than allowed: all of them


def test_default_keeps_twenty_frames_spread_over_the_drive(shared_data: Path) -> None:
    # Without frames or max_frames a drive gives at most 20 frames, as a ROS bag does: a full
    # raw drive has hundreds. Drive 0005's 22 lose two, the first and last kept.
    obs = read_kitti_raw(shared_data / RAW5)
    stems = [int(f.label) for f in obs.frames]
    kept = np.linspace(0, 21, 20).round().astype(int)
    assert len(stems) == 20 and stems == [7 * int(i) for i in kept]
    assert stems[0] == 0 and stems[-1] == 147 and len(set(stems)) == 20
    assert obs.frames_report == ("using 20 of 22 frames, spread over the recording "
                                 "(max_frames=20 by default; --data-option max_frames=N or "
                                 "frames=a:b)")
    every = read_kitti_raw(shared_data / RAW5, {"frames": ":"})
    assert len(every.frames) == 22 and every.frames_report is None
    assert read_kitti_raw(shared_data / RAW48).frames_report is None  # 3 frames: all used
    chosen = read_kitti_raw(shared_data / RAW5, {"frames": "0:20:2"})
    assert len(chosen.frames) == 10 and chosen.frames_report.startswith("using 10 of 22")
    assert "chosen by the frames / max_frames options" in chosen.frames_report


def test_object_reader_and_mixed_days(shared_data: Path) -> None:
    obs = read_kitti_object(shared_data / OBJ, {"frames": "1,2"})
    assert [f.label for f in obs.frames] == ["000001", "000002"]
    assert obs.cameras[0].width == 1242 and obs.cameras[0].frame == "cam2"
    root = shared_data / OBJ / "data/object/training"
    c = read_object_calibration(root / "calib" / "000001.txt")
    R4 = np.eye(4)
    R4[:3, :3] = c.R_rect_00
    M = c.P_rect[2] @ R4 @ c.T_cam0_velo
    assert np.max(np.abs(c.K(2) @ c.T_cam_velo(2)[:3] - M)) < 1e-9 * np.max(np.abs(M))
    with pytest.raises(InputFormatError, match="different calibration"):
        read_kitti_object(shared_data / OBJ)
    assert load_dataset(shared_data / OBJ, {"frames": "0"}).observations.cameras[0].width == 1224


def test_corrupt_velodyne_files(tmp_path: Path) -> None:
    p = tmp_path / "x.bin"
    p.write_bytes(b"")
    with pytest.raises(InputFormatError, match="empty"):
        read_velodyne_bin(p)
    p.write_bytes(np.zeros(10, dtype="<f4").tobytes())  # 40 bytes: not whole points
    with pytest.raises(InputFormatError, match="16-byte"):
        read_velodyne_bin(p)
    a = np.ones((4, 4), dtype="<f4")
    a[2, 1] = np.nan
    p.write_bytes(a.tobytes())
    with pytest.raises(InputFormatError, match="NaN"):
        read_velodyne_bin(p)
    a[2, 1] = 1.0
    p.write_bytes(a.tobytes())
    cloud = read_velodyne_bin(p)
    assert len(cloud) == 4 and np.all(cloud.intensity == 1.0)


def test_index_options() -> None:
    assert parse_index_list("0:6:2", 10, "frames") == [0, 2, 4]
    assert parse_index_list("1, 3", 10, "frames") == [1, 3]
    assert parse_index_list(7, 10, "frames") == [7]
    with pytest.raises(InputFormatError):
        parse_index_list("a-b", 10, "frames")
    assert select_frames({"frames": "3,1,5"}, 10) == [3, 1, 5]
    with pytest.raises(InputFormatError, match=r"frame\(s\) 1, 3 selected more than once"):
        select_frames({"frames": "3,1,3,1,2"}, 10)
    # a range to the end, from the end, or to exactly the last frame is what it says ...
    assert parse_index_list("7:", 10, "frames") == [7, 8, 9]
    assert parse_index_list("-2:", 10, "frames") == [8, 9]
    assert parse_index_list("0:10:4", 10, "frames") == [0, 4, 8]
    # ... one past the data is refused, not cut short to fewer frames than asked for
    with pytest.raises(InputFormatError, match=r"0:50 reaches past the last of 10 \(0..9"):
        parse_index_list("0:50", 10, "frames")
    with pytest.raises(InputFormatError, match="10: starts after the last of 10"):
        parse_index_list("10:", 10, "frames")
    with pytest.raises(InputFormatError, match="cameras: 0:5 reaches past the last of 4"):
        parse_index_list("0:5", 4, "cameras")
    with pytest.raises(InputFormatError, match="selects no frame"):
        select_frames({"frames": "5:3"}, 10)
    with pytest.raises(InputFormatError, match="0:6:0: a step of 0"):
        parse_index_list("0:6:0", 10, "frames")


def test_bad_options(shared_data: Path) -> None:
    with pytest.raises(InputFormatError, match="unknown option"):
        read_kitti_raw(shared_data / RAW48, {"camera_id": 2})
    with pytest.raises(InputFormatError, match="out of range"):
        read_kitti_raw(shared_data / RAW48, {"frames": "5"})


def test_deskew_option_moves_points_by_ego_motion(shared_data: Path) -> None:
    obs = read_kitti_raw(shared_data / RAW5, {"frames": "0", "deskew": True})
    raw = read_kitti_raw(shared_data / RAW5, {"frames": "0"})
    shift = np.abs(obs.frames[0].cloud.xyz - raw.frames[0].cloud.xyz).max()
    assert 0.01 < shift < 1.0  # 3.5 m/s and 0.15 rad/s over up to 50 ms, ranges to ~80 m


def test_deskewed_raw_frames_carry_the_lidar_velocity(shared_data: Path, tmp_path: Path) -> None:
    src = find_raw_drive(shared_data / RAW5)
    obs = read_kitti_raw(src, {"cameras": "2,3", "frames": "0:22:3", "deskew": True})
    assert len(obs.frames) == 8
    T_velo_imu = read_imu_to_velo(src)
    assert T_velo_imu is not None
    R, T = T_velo_imu[:3, :3], T_velo_imu[:3, 3]
    for f in obs.frames:
        tw = f.lidar_twist_at_image
        assert tw is not None and len(tw) == 2
        assert np.array_equal(tw[0], tw[1])  # one trigger for both cameras
        rec = np.array([float(x) for x in
                        (src / "oxts" / "data" / f"{f.label}.txt").read_text().split()])
        roll, pitch, vf, vl, vu, wz, wu = rec[[3, 4, 8, 9, 10, 19, 22]]
        v, w = tw[0][:3], tw[0][3:]
        # the drive's 3.1-6.4 m/s; the lever arm (up to 0.12 m/s) and pitch move v_x off vf:
        # measured at most 0.076 m/s on these frames
        assert 3.0 < v[0] < 6.5 and abs(v[0] - vf) < 0.1, (f.label, v, vf)
        # yaw rate: the Velodyne's z is the IMU's to 0.9 deg, measured within 5.0e-4 rad/s
        # of wz (the body rate) and 1.0e-3 of wu (the level frame's)
        assert abs(w[2] - wz) < 1e-3 and abs(w[2] - wu) < 2e-3, (f.label, w, wz, wu)
        # the same written out: rigid-body kinematics of the Velodyne's origin, r = where it
        # sits in IMU coordinates, and the level velocity turned into the IMU's axes
        c, s = np.cos(roll), np.sin(roll)
        Rx = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
        c, s = np.cos(pitch), np.sin(pitch)
        Ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
        v_imu = (Ry @ Rx).T @ np.array([vf, vl, vu])
        w_imu = rec[17:20]
        r = -R.T @ T
        # 1.2e-8 m/s apart measured: the file's 7-digit R is orthonormal to ~1e-7 only, and
        # R (w x r) = T x (R w) (the adjoint's form) holds for an exact rotation
        np.testing.assert_allclose(v, R @ (v_imu + np.cross(w_imu, r)), rtol=0, atol=1e-7)
        np.testing.assert_allclose(w, R @ w_imu, rtol=0, atol=1e-15)
    # without deskewing the motion is not known
    plain = read_kitti_raw(src, {"frames": "0:2"})
    assert all(f.lidar_twist_at_image is None for f in plain.frames)
    # without calib_imu_to_velo.txt: the IMU's axes and origin taken as the Velodyne's
    drive = tmp_path / "2011_09_26_drive_0005_sync"
    for sub in ("velodyne_points/data", "image_02/data", "oxts/data"):
        (drive / sub).mkdir(parents=True)
    stem = "0000000000"
    shutil.copy(src / "velodyne_points" / "data" / f"{stem}.bin", drive / "velodyne_points/data")
    shutil.copy(src / "image_02" / "data" / f"{stem}.png", drive / "image_02/data")
    shutil.copy(src / "oxts" / "data" / f"{stem}.txt", drive / "oxts/data")
    for name in ("calib_cam_to_cam.txt", "calib_velo_to_cam.txt"):
        shutil.copy(src / name, drive / name)
    assert read_imu_to_velo(drive) is None
    bare = read_kitti_raw(drive, {"deskew": True})
    rec = np.array([float(x) for x in (drive / "oxts/data" / f"{stem}.txt").read_text().split()])
    tw0 = bare.frames[0].lidar_twist_at_image
    assert tw0 is not None
    np.testing.assert_array_equal(tw0[0], oxts_lidar_twist(rec, None))
    np.testing.assert_array_equal(tw0[0][3:], rec[17:20])
    # the deskewing itself is unchanged by the calibration file: the same points
    np.testing.assert_array_equal(bare.frames[0].cloud.xyz, obs.frames[0].cloud.xyz)


def test_clock_offset_moves_the_deskewed_scans_on(shared_data: Path) -> None:
    # what a result's estimated offset does (ScanImageObservations.at_clock_offset), in the
    # reader: the deskewed scan moved on by the OXTS velocity to 4 ms after the trigger
    opts = {"cameras": "2", "frames": "0:22:7", "deskew": True}
    base = read_kitti_raw(shared_data / RAW5, opts)
    late = read_kitti_raw(shared_data / RAW5, {**opts, "clock_offset": 0.004})
    want = base.at_clock_offset(0.004)
    for f, g in zip(late.frames, want.frames, strict=True):
        np.testing.assert_allclose(f.cloud.xyz, g.points_for_camera(0), rtol=0, atol=1e-12)
    moved = np.linalg.norm(late.frames[0].cloud.xyz - base.frames[0].cloud.xyz, axis=1)
    # measured 0.2-6.1 cm: 3.6 m/s over 4 ms is 1.4 cm, the 0.145 rad/s turn 4.6 cm at 80 m
    assert 0.001 < moved.min() and 0.02 < moved.max() < 0.1
    with pytest.raises(InputFormatError, match="give deskew=true too"):
        read_kitti_raw(shared_data / RAW5, {"frames": "0", "clock_offset": 0.004})
    with pytest.raises(InputFormatError, match="option clock_offset: expected"):
        read_kitti_raw(shared_data / RAW5, {**opts, "clock_offset": "4ms"})
    for key, value in (("deskew", True), ("clock_offset", 0.004)):
        with pytest.raises(InputFormatError, match=f"option {key}: for KITTI raw drives"):
            read_kitti_object(shared_data / OBJ, {"frames": "1,2", key: value})
