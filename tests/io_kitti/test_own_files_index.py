"""``camlidar index``: a ``dataset.yaml`` over a folder of own files, paired by the stamps in
their names (README, "Your own files")."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from own_files_support import ros_camera_info, stereo_camera_infos

from camlidar.cli.main import main
from camlidar.data.extrinsic import Extrinsic
from camlidar.data.result import CalibrationResult
from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.io.calibration_file import load_result, save_result
from camlidar.io.dataset import load_dataset, write_dataset
from camlidar.io.file_index import index_files, stamp_from_name
from camlidar.io.image_file import write_png
from camlidar.io.scan_image_dataset import write_pcd_binary
from camlidar.sim.board_3d import simulate_board_3d
from camlidar.sim.registry import SimulatedDataset
from camlidar.sim.spinning_lidar import simulate_spinning_lidar

T_START = 1_700_000_000.0  # the recording's clock: seconds since 1970
CAMERA_DELAY = 0.012  # each image stamped 12 ms after its sweep


@pytest.mark.parametrize(("name", "value", "is_time"), [
    ("1700000000.123456.pcd", 1700000000.123456, True),
    ("cloud_1700000000.10.ply", 1700000000.10, True),
    ("1700000000123.png", 1700000000.123, True),
    ("1700000000123456.png", 1700000000.123456, True),
    ("1700000000123456789.jpg", 1700000000.123456789, True),
    ("1700000000.bin", 1700000000.0, True),
    # ROS's sec and nanosec as two integers, the nanoseconds zero-padded
    ("1700000000_123456789.png", 1700000000.123456789, True),
    ("lidar-1700000000-000000500.pcd", 1700000000.0000005, True),
    ("1700000000_000000000_left.png", 1700000000.0, True),
    ("000123.pcd", 123.0, False),
    ("left_0042.png", 42.0, False),
])
def test_stamps_from_file_names(name: str, value: float, is_time: bool) -> None:
    got, kind = stamp_from_name(name)
    # the double nearest the decimal stamp, as the literal is (float64 resolves 0.24 us there)
    assert kind is is_time and got == value


@pytest.mark.parametrize(("name", "match"), [
    ("cloud.pcd", "holds no number"),
    ("17000000001.pcd", "11 digits: not a frame number"),
    # unpadded nanoseconds and padded microseconds look alike
    ("1700000000_5000.png", r"write the nanoseconds with all 9 digits \(1700000000_000005000"),
])
def test_names_without_a_usable_number_are_refused(name: str, match: str) -> None:
    with pytest.raises(InputFormatError, match=match):
        stamp_from_name(name)


def test_sec_nsec_names_pair_across_a_second(tmp_path: Path) -> None:
    """Names of ROS's (sec, nanosec): an image 10 ms before the next second pairs with the
    sweep 5 ms after it, and each frame keeps both stamps to the nanosecond's double."""
    for rel in ("lidar/1700000000_500000000.pcd", "lidar/1700000001_005000000.pcd",
                "cam0/1700000000_512000000.png", "cam0/1700000000_995000000.png"):
        (tmp_path / rel).parent.mkdir(exist_ok=True)
        (tmp_path / rel).touch()
    found = index_files(tmp_path, "lidar/*.pcd", ["cam0/*.png"], tolerance=0.02)
    assert found.by_time
    assert [f["cloud"] for f in found.frames] == ["lidar/1700000000_500000000.pcd",
                                                   "lidar/1700000001_005000000.pcd"]
    assert [f["images"] for f in found.frames] == [["cam0/1700000000_512000000.png"],
                                                    ["cam0/1700000000_995000000.png"]]
    assert [f["stamp"] for f in found.frames] == [1700000000.5, 1700000001.005]
    assert [f["image_stamps"] for f in found.frames] == [[1700000000.512], [1700000000.995]]


def _camchain(cams: Any, T_cam_rig: Any) -> str:
    doc = {}
    for k, (cam, T) in enumerate(zip(cams, T_cam_rig, strict=True)):
        fx, fy, cx, cy = (float(cam.K[0, 0]), float(cam.K[1, 1]), float(cam.K[0, 2]),
                          float(cam.K[1, 2]))
        d = [float(v) for v in np.r_[np.asarray(cam.dist, dtype=float), np.zeros(4)][:4]]
        entry: dict[str, Any] = {"camera_model": "pinhole", "intrinsics": [fx, fy, cx, cy],
                                 "distortion_model": "radtan", "distortion_coeffs": d,
                                 "resolution": [cam.width, cam.height]}
        if k:  # T_cn_cnm1: camera k-1's points into camera k
            entry["T_cn_cnm1"] = (np.asarray(T) @ se3.inverse(T_cam_rig[k - 1])).tolist()
        doc[f"cam{k}"] = entry
    return yaml.safe_dump(doc)


def _recording(folder: Path, ds: SimulatedDataset, names: str = "time") -> None:
    """The simulated frames as a recorder writes them: ``lidar/<ns>.pcd`` and
    ``cam<k>/<s>.png`` 12 ms later (``names="time"``), or ``lidar/000k.pcd`` and
    ``cam<k>/000k.png``; camera 0 has one more image than there are sweeps."""
    obs = ds.observations
    (folder / "lidar").mkdir(parents=True)
    for k in range(len(obs.cameras)):
        (folder / f"cam{k}").mkdir()
    for n, fr in enumerate(obs.frames):
        t = T_START + 0.5 * n
        cloud_name = f"{round(t * 1e9)}.pcd" if names == "time" else f"{n:04d}.pcd"
        write_pcd_binary(folder / "lidar" / cloud_name, fr.cloud)
        for k, img in enumerate(fr.images):
            img_name = (f"{t + CAMERA_DELAY + 0.001 * k:.6f}.png" if names == "time"
                        else f"{n:04d}.png")
            write_png(folder / f"cam{k}" / img_name, img.pixels)
    extra = (f"{T_START + 0.5 * len(obs.frames):.6f}.png" if names == "time"
             else f"{len(obs.frames):04d}.png")
    write_png(folder / "cam0" / extra, obs.frames[0].images[0].pixels)


@pytest.fixture(scope="module")
def garage() -> SimulatedDataset:
    return simulate_spinning_lidar(1, scene="garage", n_scans=6, width=414, height=125)


def test_an_indexed_recording_reads_and_calibrates(
        tmp_path: Path, garage: SimulatedDataset, capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "run"
    _recording(folder, garage)
    (folder / "ost.yaml").write_text(ros_camera_info(garage.observations.cameras[0]))
    rc = main(["index", str(folder), "--clouds", "lidar/*.pcd", "--images", "cam0/*.png",
               "--camera", "ost.yaml"])
    printed = capsys.readouterr().out
    assert rc == 0, printed
    assert "6 frames, paired by the times in the file names" in printed
    assert "kept 6 cam0-lidar pairs within 50 ms" in printed
    assert "dropped 1 cam0 files: 1 no partner within tolerance" in printed
    assert f"next: camlidar calibrate mi {folder} --init" in printed
    obs = load_dataset(folder).observations
    assert len(obs.frames) == 6 and obs.nominal is None
    for n, (fr, src) in enumerate(zip(obs.frames, garage.observations.frames, strict=True)):
        assert np.array_equal(fr.cloud.xyz, src.cloud.xyz)
        assert np.array_equal(fr.images[0].pixels, src.images[0].pixels)
        assert fr.cloud.stamp == round((T_START + 0.5 * n) * 1e9) / 10**9
        assert fr.images[0].stamp == pytest.approx(fr.cloud.stamp + CAMERA_DELAY, abs=1e-6)
    assert obs.cameras[0].K.tolist() == garage.observations.cameras[0].K.tolist()

    # the starting guess from a result file, then `calibrate` needs nothing more
    assert garage.observations.nominal is not None
    guess = tmp_path / "guess.yaml"
    save_result(CalibrationResult("guess", (Extrinsic(garage.observations.nominal, "cam0",
                                                      "lidar"),)), guess)
    assert main(["index", str(folder), "--clouds", "lidar/*.pcd", "--images", "cam0/*.png",
                 "--camera", "ost.yaml", "--init", str(guess)]) == 1
    assert "exists (--force replaces it)" in capsys.readouterr().err
    assert main(["index", str(folder), "--clouds", "lidar/*.pcd", "--images", "cam0/*.png",
                 "--camera", "ost.yaml", "--init", str(guess), "--force"]) == 0
    out = tmp_path / "r.yaml"
    assert main(["calibrate", "mi", str(folder), "-o", str(out)]) == 0
    d = se3.se3_log(load_result(out).primary.T @ se3.inverse(garage.truth.primary.T))
    # the bounds of the garage written by hand (test_own_files.py)
    assert np.degrees(np.linalg.norm(d[3:])) < 0.2 and np.linalg.norm(d[:3]) < 0.02, d


def test_frame_numbers_and_a_rig_from_a_camchain(tmp_path: Path) -> None:
    rig = simulate_spinning_lidar(0, scene="street", n_scans=3, cameras=2, width=138,
                                  height=42)
    obs = rig.observations
    folder = tmp_path / "numbered"
    _recording(folder, rig, names="number")
    (folder / "camchain.yaml").write_text(_camchain(obs.cameras, obs.T_cam_rig))
    # camera 1 misses frame 1: that frame is dropped, the others kept
    (folder / "cam1" / "0001.png").unlink()
    assert main(["index", str(folder), "--clouds", "lidar/*.pcd", "--images", "cam0/*.png",
                 "cam1/*.png", "--camera", "camchain.yaml"]) == 0
    back = load_dataset(folder).observations
    assert [f.label for f in back.frames] == ["0000", "0002"]
    for fr, n in zip(back.frames, (0, 2), strict=True):
        assert np.array_equal(fr.cloud.xyz, obs.frames[n].cloud.xyz)
        assert all(np.array_equal(a.pixels, b.pixels)
                   for a, b in zip(fr.images, obs.frames[n].images, strict=True))
    np.testing.assert_allclose(back.T_cam_rig[1], obs.T_cam_rig[1], rtol=0, atol=1e-12)


def test_a_stereo_rig_from_its_camera_info_files(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The two ROS camera_info files of the rig's stereo calibration instead of a camchain:
    the rig's transform comes back from their rectification and projection; files that do
    not say how the cameras sit are refused before anything is written."""
    rig = simulate_spinning_lidar(0, scene="street", n_scans=2, cameras=2, width=138,
                                  height=42)
    obs = rig.observations
    folder = tmp_path / "stereo"
    _recording(folder, rig, names="number")
    left, right = stereo_camera_infos(obs.cameras[0], obs.cameras[1], obs.T_cam_rig[1])
    (folder / "left.yaml").write_text(left)
    (folder / "right.yaml").write_text(right)
    args = ["index", str(folder), "--clouds", "lidar/*.pcd", "--images", "cam0/*.png",
            "cam1/*.png", "--camera"]
    assert main([*args, "left.yaml", "right.yaml"]) == 0
    assert yaml.safe_load((folder / "dataset.yaml").read_text())["cameras"] == [
        "left.yaml", "right.yaml"]
    back = load_dataset(folder).observations
    np.testing.assert_allclose(back.T_cam_rig[1], obs.T_cam_rig[1], rtol=0, atol=1e-12)
    capsys.readouterr()
    (folder / "dataset.yaml").unlink()
    (folder / "plain.yaml").write_text(ros_camera_info(obs.cameras[1]))
    for files, words in ((["left.yaml", "plain.yaml"], "do not say how the cameras sit"),
                         (["right.yaml", "left.yaml"], "give the reference \\(left\\) camera"),
                         (["left.yaml"], "or the ROS camera_info files of one stereo"),
                         (["left.yaml", "right.yaml", "plain.yaml"], "3 files for 2 image")):
        assert main([*args, *files]) == 1
        err = capsys.readouterr().err
        assert re.search(words, err), err
        assert not (folder / "dataset.yaml").exists()


def test_index_mistakes_are_refused_and_nothing_is_written(
        tmp_path: Path, garage: SimulatedDataset, capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "run"
    _recording(folder, garage)
    (folder / "ost.yaml").write_text(ros_camera_info(garage.observations.cameras[0]))
    cases = [
        (["--clouds", "velodyne/*.pcd", "--images", "cam0/*.png", "--camera", "ost.yaml"],
         "clouds: no file matches 'velodyne/*.pcd'"),
        (["--clouds", "cam0/*.png", "--images", "cam0/*.png", "--camera", "ost.yaml"],
         "is not a cloud file camlidar reads"),
        (["--clouds", "/elsewhere/*.pcd", "--images", "cam0/*.png", "--camera", "ost.yaml"],
         "give a pattern inside"),
        (["--clouds", "lidar/*.pcd", "--images", "cam0/*.png", "cam0/*.png", "--camera",
          "ost.yaml"], "2 image pattern(s) need one Kalibr camchain of 2 cameras"),
        (["--clouds", "lidar/*.pcd", "--images", "cam0/*.png", "--camera", "ost.yaml",
          "--tolerance", "0.005"], "no frame paired: no image within 5 ms of a cloud"),
        (["--clouds", "lidar/*.pcd", "--images", "cam0/*.png", "--camera", "none.yaml"],
         "none.yaml"),
    ]
    for extra, msg in cases:
        assert main(["index", str(folder), *extra]) == 1, extra
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and msg in err, (extra, err)
        assert not (folder / "dataset.yaml").exists()
    (folder / "cam0" / "0007.png").write_bytes(b"")
    with pytest.raises(InputFormatError, match="mixes names with times and frame numbers"):
        index_files(folder, "lidar/*.pcd", ["cam0/*.png"])


def test_board_views_for_checkerboard_3d(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    sim = simulate_board_3d(5, n_views=6, range_noise=0.0, image_noise=0.0, supersample=3)
    obs = sim.observations
    folder = tmp_path / "boards"
    (folder / "lidar").mkdir(parents=True)
    (folder / "cam").mkdir()
    for n, v in enumerate(obs.views):
        write_pcd_binary(folder / f"lidar/{n:06d}.pcd", v.cloud)
        write_png(folder / f"cam/{n:06d}.png", v.image.pixels)
    (folder / "ost.yaml").write_text(ros_camera_info(obs.camera))
    args = ["index", str(folder), "--clouds", "lidar/*.pcd", "--images", "cam/*.png",
            "--camera", "ost.yaml"]
    b = obs.board
    assert main([*args, "--board", f"{b.cols},{b.rows},{b.square}"]) == 0
    assert f"next: camlidar calibrate checkerboard-3d {folder} -o" in capsys.readouterr().out
    back = load_dataset(folder).observations
    assert back.board == obs.board and len(back.views) == 6
    for v, w in zip(back.views, obs.views, strict=True):
        assert np.array_equal(v.cloud.xyz, w.cloud.xyz)
        assert np.array_equal(v.image.pixels, w.image.pixels)
    # the same calibration, bit for bit, as of the simulator's own dataset folder
    out, ref = tmp_path / "r.yaml", tmp_path / "ref.yaml"
    write_dataset("board-scan", obs, tmp_path / "sim")
    assert main(["calibrate", "checkerboard-3d", str(folder), "-o", str(out)]) == 0
    assert main(["calibrate", "checkerboard-3d", str(tmp_path / "sim"), "-o", str(ref)]) == 0
    T = load_result(out).primary.T
    assert np.array_equal(T, load_result(ref).primary.T)
    # measured: 0.29 cm / 0.17 deg from the truth (six noise-free views)
    d = se3.se3_log(T @ se3.inverse(sim.truth.primary.T))
    assert np.linalg.norm(d[:3]) < 1e-2 and np.degrees(np.linalg.norm(d[3:])) < 0.5, d
    capsys.readouterr()
    for extra, msg in ((["--board", "7x5"], "--board: expected COLS,ROWS,SQUARE"),
                       (["--board", "7,5,0"], "a positive square in metres"),
                       (["--board", "7,5,0.1", "--init", str(out)],
                        "checkerboard-3d needs no starting guess")):
        assert main([*args, "--force", *extra]) == 1
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and msg in err, err
