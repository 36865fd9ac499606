"""Camera intrinsics from ROS camera_info YAML and Kalibr camchains (io.camera_file)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from own_files_support import ros_camera_info, stereo_camera_infos

from camlidar.data.sensors import PointCloud
from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.geometry.camera import FisheyeCamera, PinholeCamera, camera_to_dict
from camlidar.io.camera_file import read_camera_file, stereo_rig_from_ros
from camlidar.io.dataset import load_dataset
from camlidar.io.scan_image_dataset import write_pcd_binary

# camera_calibration's ost.yaml for a 640 x 480 camera, as the ROS tools write it
ROS_OST = """image_width: 640
image_height: 480
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [612.5, 0.0, 321.25, 0.0, 611.75, 238.5, 0.0, 0.0, 1.0]
distortion_model: {model}
distortion_coefficients:
  rows: 1
  cols: {n}
  data: {coeffs}
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [600.0, 0.0, 320.0, 0.0, 0.0, 600.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0]
"""

VGA = (480, 640)
K_OST = np.array([[612.5, 0.0, 321.25], [0.0, 611.75, 238.5], [0.0, 0.0, 1.0]])


def _ros(tmp_path: Path, model: str, coeffs: list[float], name: str = "ost.yaml") -> Path:
    p = tmp_path / name
    p.write_text(ROS_OST.format(model=model, n=len(coeffs), coeffs=coeffs))
    return p


def _stereo_pair() -> np.ndarray:
    """T_cn_cnm1 of a stereo pair 12 cm apart, turned 1 degree about y."""
    return se3.make_transform(se3.so3_exp([0.0, np.radians(1.0), 0.0]), [-0.12, 0.001, 0.002])


def _camchain(T10: np.ndarray, T21: np.ndarray | None = None) -> str:
    cams = {
        "cam0": {"camera_model": "pinhole", "intrinsics": [700.0, 701.0, 640.5, 360.25],
                 "distortion_model": "radtan",
                 "distortion_coeffs": [-0.28, 0.07, 0.0002, -0.0001],
                 "resolution": [1280, 720], "rostopic": "/cam0/image_raw"},
        "cam1": {"camera_model": "pinhole", "intrinsics": [380.0, 380.5, 400.0, 300.0],
                 "distortion_model": "equidistant",
                 "distortion_coeffs": [0.01, -0.002, 0.0003, -0.00004],
                 "resolution": [800, 600], "T_cn_cnm1": T10.tolist(),
                 "cam_overlaps": [0], "rostopic": "/cam1/image_raw"},
    }
    if T21 is not None:
        cams["cam2"] = {**cams["cam0"], "T_cn_cnm1": T21.tolist()}
    return yaml.safe_dump(cams)


@pytest.mark.parametrize(
    ("model", "coeffs", "cls", "dist"),
    [("plumb_bob", [-0.3, 0.1, 0.001, -0.002, 0.0], PinholeCamera,
      [-0.3, 0.1, 0.001, -0.002, 0.0]),
     ("rational_polynomial", [-0.3, 0.1, 0.001, -0.002, 0.01, 0.02, 0.0, 0.003], PinholeCamera,
      [-0.3, 0.1, 0.001, -0.002, 0.01, 0.02, 0.0, 0.003]),
     ("equidistant", [0.02, -0.01, 0.003, -0.0005], FisheyeCamera,
      [0.02, -0.01, 0.003, -0.0005])],
)
def test_ros_camera_info_yaml(tmp_path: Path, model: str, coeffs: list[float], cls: type,
                              dist: list[float]) -> None:
    (cam,), Ts = read_camera_file(_ros(tmp_path, model, coeffs))
    assert Ts is None and isinstance(cam, cls) and cam.frame == "cam0"
    assert np.array_equal(cam.K, K_OST) and (cam.width, cam.height) == (640, 480)
    assert camera_to_dict(cam)["dist"] == dist
    (named,), _ = read_camera_file(_ros(tmp_path, model, coeffs), ["left"])
    assert named.frame == "left"


def test_kalibr_camchain(tmp_path: Path) -> None:
    T10, T21 = _stereo_pair(), se3.make_transform(se3.so3_exp([0.0, 0.0, 0.01]), [0.3, 0.0, 0.0])
    p = tmp_path / "camchain.yaml"
    p.write_text(_camchain(T10, T21))
    cams, Ts = read_camera_file(p)
    assert [c.frame for c in cams] == ["cam0", "cam1", "cam2"]
    c0, c1, _ = cams
    assert isinstance(c0, PinholeCamera) and isinstance(c1, FisheyeCamera)
    assert np.array_equal(c0.K, [[700.0, 0.0, 640.5], [0.0, 701.0, 360.25], [0.0, 0.0, 1.0]])
    # radtan's r1 r2 are OpenCV's p1 p2
    assert camera_to_dict(c0)["dist"] == [-0.28, 0.07, 0.0002, -0.0001, 0.0]
    assert camera_to_dict(c1)["dist"] == [0.01, -0.002, 0.0003, -0.00004]
    assert (c1.width, c1.height) == (800, 600)
    assert Ts is not None and np.array_equal(Ts[0], np.eye(4))
    # T_cam_rig of camera n chains T_cn_cnm1: a point of camera 0 lands in camera 2 through 1
    assert np.array_equal(Ts[1], T10) and np.allclose(Ts[2], T21 @ T10, atol=1e-15)


def test_camera_files_refused_by_name(tmp_path: Path) -> None:
    with pytest.raises(InputFormatError, match=r"distortion_model 'unified' with 5"):
        read_camera_file(_ros(tmp_path, "unified", [0.0] * 5))
    p = _ros(tmp_path, "plumb_bob", [0.0] * 5)
    p.write_text(p.read_text().replace("612.5", "0.0"))
    with pytest.raises(InputFormatError, match="not calibrated"):
        read_camera_file(p)
    chain = yaml.safe_load(_camchain(_stereo_pair()))
    for edit, words in (
        (lambda d: d["cam1"].update(camera_model="omni"), "camera_model 'omni'"),
        (lambda d: d["cam0"].update(distortion_model="fov"), "distortion_model 'fov'"),
        (lambda d: d["cam1"].pop("T_cn_cnm1"), "cam1: missing field 'T_cn_cnm1'"),
        (lambda d: d["cam1"]["T_cn_cnm1"][0].__setitem__(0, 2.0), "not a proper orthonormal"),
        (lambda d: d.update(cam3=d["cam1"]), r"cam0, cam1, \.\.\. in turn"),
    ):
        bad = yaml.safe_load(yaml.safe_dump(chain))
        edit(bad)
        q = tmp_path / "chain.yaml"
        q.write_text(yaml.safe_dump(bad))
        with pytest.raises(InputFormatError, match=words):
            read_camera_file(q)
    q.write_text("just: text\n")
    with pytest.raises(InputFormatError, match="neither a ROS camera_info file"):
        read_camera_file(q)


def _folder(tmp_path: Path, cameras: object, sizes: list[tuple[int, int]],
            **extra: object) -> Path:
    """A one-frame scan-image folder with ``cameras`` as given and blank images of
    ``sizes`` ((height, width) per camera)."""
    ds = tmp_path / "ds"
    ds.mkdir(exist_ok=True)
    rng = np.random.default_rng(3)
    write_pcd_binary(ds / "c.pcd", PointCloud(rng.uniform(-9, 9, (40, 3)), rng.uniform(0, 1, 40)))
    for k, hw in enumerate(sizes):
        assert cv2.imwrite(str(ds / f"i{k}.png"), np.zeros(hw, np.uint8))
    doc = {"camlidar_dataset": 1, "kind": "scan-image", "cameras": cameras,
           "frames": [{"cloud": "c.pcd", "images": [f"i{k}.png" for k in range(len(sizes))]}],
           **extra}
    (ds / "dataset.yaml").write_text(yaml.safe_dump(doc))
    return ds


def test_dataset_cameras_from_files(tmp_path: Path) -> None:
    ros = _ros(tmp_path, "plumb_bob", [-0.3, 0.1, 0.0, 0.0, 0.0])
    (tmp_path / "ds").mkdir()
    (tmp_path / "ds" / "ost.yaml").write_text(ros.read_text())
    # one ROS file: no T_cam_rig needed
    obs = load_dataset(_folder(tmp_path, ["ost.yaml"], [VGA])).observations
    assert np.array_equal(obs.cameras[0].K, K_OST) and np.array_equal(obs.T_cam_rig[0], np.eye(4))
    # a camchain as the cameras: its transforms are the rig's
    (tmp_path / "ds" / "camchain.yaml").write_text(_camchain(_stereo_pair()))
    obs = load_dataset(_folder(tmp_path, "camchain.yaml", [(720, 1280), (600, 800)])).observations
    assert [c.frame for c in obs.cameras] == ["cam0", "cam1"]
    assert np.array_equal(obs.T_cam_rig[1], _stereo_pair())
    # two ROS files: the rig's transforms must be given, and are then taken as given
    with pytest.raises(InputFormatError, match=r"missing field 'T_cam_rig' \(needed for 2"):
        load_dataset(_folder(tmp_path, ["ost.yaml", "ost.yaml"], [VGA, VGA]))
    T = _stereo_pair()
    obs = load_dataset(_folder(tmp_path, ["ost.yaml", "ost.yaml"], [VGA, VGA],
                               T_cam_rig=[np.eye(4).tolist(), T.tolist()])).observations
    assert [c.frame for c in obs.cameras] == ["cam0", "cam1"]
    assert np.array_equal(obs.T_cam_rig[1], T)
    with pytest.raises(InputFormatError, match="holds 2 cameras"):
        load_dataset(_folder(tmp_path, ["camchain.yaml"], [VGA]))


# a stereo pair of VGA cameras, each with its own intrinsics and distortion
_LEFT = PinholeCamera(np.array([[700.0, 0.0, 320.5], [0.0, 701.0, 240.25], [0.0, 0.0, 1.0]]),
                      np.array([-0.2, 0.05, 0.001, -0.001, 0.0]), 640, 480, "cam0")
_RIGHT = PinholeCamera(np.array([[707.0, 0.0, 318.0], [0.0, 702.5, 241.0], [0.0, 0.0, 1.0]]),
                       np.array([-0.18, 0.04, 0.0, 0.001, 0.0]), 640, 480, "cam1")


@pytest.mark.parametrize("t_cm", [(-54.0, 0.3, 0.4), (0.2, -30.0, 1.0)])
def test_a_stereo_calibration_s_camera_info_files_give_the_rig(
        tmp_path: Path, t_cm: tuple[float, float, float]) -> None:
    """The ROS camera_info files of one stereo calibration (rectification and projection as
    OpenCV's stereoRectify gives them, a horizontal and a vertical pair) say how the cameras
    sit: T_cam1_cam0 comes back exact, and a dataset of the two files needs no T_cam_rig."""
    T = se3.make_transform(se3.so3_exp([0.01, np.radians(1.0), -0.005]), np.array(t_cm) / 100)
    left, right = stereo_camera_infos(_LEFT, _RIGHT, T)
    (tmp_path / "left.yaml").write_text(left)
    (tmp_path / "right.yaml").write_text(right)
    rig = stereo_rig_from_ros([tmp_path / "left.yaml", tmp_path / "right.yaml"])
    assert rig is not None and np.array_equal(rig[0], np.eye(4))
    np.testing.assert_allclose(rig[1], T, rtol=0, atol=1e-12)
    (tmp_path / "ds").mkdir()
    for name in ("left.yaml", "right.yaml"):
        (tmp_path / "ds" / name).write_text((tmp_path / name).read_text())
    obs = load_dataset(_folder(tmp_path, ["left.yaml", "right.yaml"], [VGA, VGA])).observations
    np.testing.assert_allclose(obs.T_cam_rig[1], T, rtol=0, atol=1e-12)
    assert np.array_equal(obs.cameras[1].K, _RIGHT.K)  # the raw camera, not the rectified


def test_camera_info_files_that_are_no_stereo_set(tmp_path: Path) -> None:
    T = se3.make_transform(np.eye(3), [-0.54, 0.0, 0.0])
    left, right = stereo_camera_infos(_LEFT, _RIGHT, T)
    files = {"left.yaml": left, "right.yaml": right, "plain.yaml": ros_camera_info(_LEFT),
             "ost.yaml": ROS_OST.format(model="plumb_bob", n=5, coeffs=[0.0] * 5)}
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    paths = {name: tmp_path / name for name in files}
    # single cameras' files say nothing about a rig: None, and the dataset asks for T_cam_rig
    assert stereo_rig_from_ros([paths["ost.yaml"], paths["ost.yaml"]]) is None
    assert stereo_rig_from_ros([paths["plain.yaml"], paths["right.yaml"]]) is None
    with pytest.raises(InputFormatError, match="give the reference \\(left\\) camera first"):
        stereo_rig_from_ros([paths["right.yaml"], paths["left.yaml"]])
    doc = yaml.safe_load(right)
    doc["projection_matrix"]["data"][0] += 1.0  # another rectified focal length
    (tmp_path / "other.yaml").write_text(yaml.safe_dump(doc))
    with pytest.raises(InputFormatError, match="not one rectified stereo set"):
        stereo_rig_from_ros([paths["left.yaml"], tmp_path / "other.yaml"])
    doc = yaml.safe_load(right)
    doc["rectification_matrix"]["data"][0] = 2.0
    (tmp_path / "bent.yaml").write_text(yaml.safe_dump(doc))
    with pytest.raises(InputFormatError, match="rectification_matrix is not a rotation"):
        stereo_rig_from_ros([paths["left.yaml"], tmp_path / "bent.yaml"])
    doc = yaml.safe_load(right)
    doc["projection_matrix"]["data"] = [1.0, 2.0]
    (tmp_path / "short.yaml").write_text(yaml.safe_dump(doc))
    with pytest.raises(InputFormatError, match="'projection_matrix' is not 3x4 finite numbers"):
        stereo_rig_from_ros([paths["left.yaml"], tmp_path / "short.yaml"])


def test_board_scan_camera_from_a_file(tmp_path: Path) -> None:
    ds = tmp_path / "board"
    ds.mkdir()
    (ds / "ost.yaml").write_text(_ros(tmp_path, "plumb_bob", [0.1, 0.0, 0.0, 0.0, 0.0]).read_text())
    rng = np.random.default_rng(4)
    write_pcd_binary(ds / "c.pcd", PointCloud(rng.uniform(-9, 9, (40, 3))))
    assert cv2.imwrite(str(ds / "i.png"), np.zeros(VGA, np.uint8))
    doc = {"camlidar_dataset": 1, "kind": "board-scan", "camera": "ost.yaml",
           "board": {"cols": 7, "rows": 5, "square": 0.1},
           "views": [{"cloud": "c.pcd", "image": "i.png"}]}
    (ds / "dataset.yaml").write_text(yaml.safe_dump(doc))
    obs = load_dataset(ds).observations
    assert np.array_equal(obs.camera.K, K_OST) and obs.camera.frame == "cam0"
    (ds / "camchain.yaml").write_text(_camchain(_stereo_pair()))
    (ds / "dataset.yaml").write_text(yaml.safe_dump({**doc, "camera": "camchain.yaml"}))
    with pytest.raises(InputFormatError, match="holds 2 cameras, a board view needs one"):
        load_dataset(ds)
