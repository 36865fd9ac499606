"""Exports: each text parses back to the same T, in the stated direction."""

from __future__ import annotations

import json
import shlex
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import yaml

from camlidar.cli.main import main
from camlidar.data.extrinsic import Extrinsic
from camlidar.data.result import CalibrationResult
from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.io.calibration_file import save_result
from camlidar.io.export import EXPORT_FORMATS, export_text

# A generic pose: all three angles non-zero and away from gimbal lock, so an argument-order
# mistake (yaw <-> roll, xyzw <-> wxyz) changes T.
XYZ_RPY = np.array([0.12, -0.34, 0.56, 0.3, -0.2, 1.1])
T_CAM_LIDAR = se3.transform_from_xyz_rpy(XYZ_RPY)


def _result() -> CalibrationResult:
    cov = np.diag([1e-6, 4e-6, 9e-6, 1e-5, 2e-5, 3e-5])
    return CalibrationResult("test", (Extrinsic(T_CAM_LIDAR, "cam0", "lidar", cov),))


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _fixed_axis_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF / tf setRPY: roll about fixed x, then pitch about fixed y, then yaw about fixed z."""
    return _rz(yaw) @ _ry(pitch) @ _rx(roll)


def _tf_set_rpy_quat(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """tf2::Quaternion::setRPY written out (x, y, z, w), independent of scipy."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.array([
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ])


def _command_tokens(text: str) -> list[str]:
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    assert len(lines) == 1
    return shlex.split(lines[0])


def test_convention_is_fixed_axis_rpy() -> None:
    roll, pitch, yaw = XYZ_RPY[3:]
    np.testing.assert_allclose(T_CAM_LIDAR[:3, :3], _fixed_axis_rpy(roll, pitch, yaw),
                               atol=1e-15)
    q = _tf_set_rpy_quat(roll, pitch, yaw)
    np.testing.assert_allclose(se3.matrix_from_quat_xyzw(q), T_CAM_LIDAR[:3, :3], atol=1e-15)


def test_tf_ros1_argument_order() -> None:
    tok = _command_tokens(export_text(_result(), "tf"))
    assert tok[:3] == ["rosrun", "tf2_ros", "static_transform_publisher"]
    vals = [float(v) for v in tok[3:9]]
    assert tok[9:] == ["cam0", "lidar"]
    x, y, z, yaw, pitch, roll = vals
    T = se3.make_transform(_fixed_axis_rpy(roll, pitch, yaw), [x, y, z])
    np.testing.assert_allclose(T, T_CAM_LIDAR, atol=1e-12)
    # yaw is the 4th argument: the camlidar yaw, not the roll.
    assert yaw == pytest.approx(XYZ_RPY[5], abs=1e-12)


def test_tf2_ros2_named_arguments_and_quaternion() -> None:
    tok = _command_tokens(export_text(_result(), "tf2"))
    assert tok[:4] == ["ros2", "run", "tf2_ros", "static_transform_publisher"]
    args = dict(zip(tok[4::2], tok[5::2], strict=True))
    assert args["--frame-id"] == "cam0" and args["--child-frame-id"] == "lidar"
    q = np.array([float(args[k]) for k in ("--qx", "--qy", "--qz", "--qw")])
    np.testing.assert_array_equal(q, _result().primary.quaternion_xyzw())
    t = [float(args[k]) for k in ("--x", "--y", "--z")]
    T = se3.make_transform(se3.matrix_from_quat_xyzw(q), t)
    np.testing.assert_allclose(T, T_CAM_LIDAR, atol=1e-12)


def test_urdf_fixed_joint_parses() -> None:
    root = ET.fromstring(export_text(_result(), "urdf"))
    assert root.tag == "robot"
    joint = root.find("joint")
    assert joint is not None and joint.get("type") == "fixed"
    assert joint.find("parent").get("link") == "cam0"  # type: ignore[union-attr]
    assert joint.find("child").get("link") == "lidar"  # type: ignore[union-attr]
    origin = joint.find("origin")
    assert origin is not None
    xyz = [float(v) for v in origin.get("xyz", "").split()]
    roll, pitch, yaw = (float(v) for v in origin.get("rpy", "").split())
    T = se3.make_transform(_fixed_axis_rpy(roll, pitch, yaw), xyz)
    np.testing.assert_allclose(T, T_CAM_LIDAR, atol=1e-12)
    assert {ln.get("name") for ln in root.findall("link")} == {"cam0", "lidar"}


def test_kalibr_yaml() -> None:
    text = export_text(_result(), "kalibr")
    assert "T_cn_cnm1" in text  # the naming is explained
    doc = yaml.safe_load(text)
    T = np.array(doc["cam0"]["T_cam_lidar"])
    np.testing.assert_array_equal(T, T_CAM_LIDAR)
    assert doc["cam0"]["parent_frame"] == "cam0" and doc["cam0"]["child_frame"] == "lidar"


def test_a_clock_offset_travels_as_kalibr_timeshift_and_in_json() -> None:
    res = CalibrationResult("mi", _result().extrinsics,
                            {"clock_offset_ms": 28.62, "clock_offset_sigma_ms": 2.6})
    doc = yaml.safe_load(export_text(res, "kalibr"))
    assert doc["cam0"]["timeshift_cam_lidar"] == 0.02862  # t_lidar = t_cam + shift
    # the same shift whichever way the matrix is written
    inv = yaml.safe_load(export_text(res, "kalibr", parent="lidar", child="cam0"))
    assert inv["lidar"]["timeshift_cam_lidar"] == 0.02862
    assert "timeshift" not in export_text(_result(), "kalibr")
    j = json.loads(export_text(res, "json"))
    assert j["clock_offset_s"] == 0.02862 and j["clock_offset_sigma_s"] == 0.0026
    assert "clock_offset_s" not in json.loads(export_text(_result(), "json"))


def test_kitti_line() -> None:
    text = export_text(_result(), "kitti")
    rows = {}
    for line in text.splitlines():
        key, value = line.split(":", 1)  # how KITTI readers parse; the comment has a colon
        try:
            rows[key] = np.array([float(v) for v in value.split()])
        except ValueError:
            pass
    assert list(rows) == ["Tr_velo_to_cam"]
    Tr = rows["Tr_velo_to_cam"].reshape(3, 4)
    np.testing.assert_array_equal(Tr, T_CAM_LIDAR[:3])
    assert "x_cam0 = Tr_velo_to_cam @ x_lidar" in text


def test_json() -> None:
    doc = json.loads(export_text(_result(), "json"))
    np.testing.assert_array_equal(np.array(doc["T_parent_child"]), T_CAM_LIDAR)
    assert doc["parent"] == "cam0" and doc["child"] == "lidar"
    assert "p_cam0 = T @ p_lidar" in doc["direction"]
    np.testing.assert_allclose(doc["sigma_rho_phi"], np.sqrt([1e-6, 4e-6, 9e-6, 1e-5, 2e-5,
                                                              3e-5]), rtol=1e-15)


def test_direction_known_point_and_inverse() -> None:
    """A point at the lidar origin lands at t in the camera: the export is T_cam_lidar."""
    doc = json.loads(export_text(_result(), "json"))
    T = np.array(doc["T_parent_child"])
    p_lidar = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    p_cam = se3.transform_points(T, p_lidar)
    np.testing.assert_allclose(p_cam[0], XYZ_RPY[:3], atol=1e-15)
    np.testing.assert_allclose(p_cam[1] - p_cam[0], T_CAM_LIDAR[:3, 0], atol=1e-15)
    # Asking for the other direction exports the exact inverse, with frames swapped.
    tok = _command_tokens(export_text(_result(), "tf2", parent="lidar", child="cam0"))
    args = dict(zip(tok[4::2], tok[5::2], strict=True))
    assert args["--frame-id"] == "lidar" and args["--child-frame-id"] == "cam0"
    q = [float(args[k]) for k in ("--qx", "--qy", "--qz", "--qw")]
    T_back = se3.make_transform(se3.matrix_from_quat_xyzw(q),
                                [float(args[k]) for k in ("--x", "--y", "--z")])
    np.testing.assert_allclose(T_back @ T_CAM_LIDAR, np.eye(4), atol=1e-12)


def test_bad_requests_raise() -> None:
    with pytest.raises(InputFormatError, match="not one of"):
        export_text(_result(), "yaml")
    with pytest.raises(InputFormatError, match="both --parent and --child"):
        export_text(_result(), "tf", parent="cam0")
    with pytest.raises(InputFormatError, match="export with --parent cam0 --child lidar"):
        export_text(_result(), "kitti", parent="lidar", child="cam0")
    with pytest.raises(InputFormatError, match="no extrinsic T_cam1_lidar"):
        export_text(_result(), "tf", parent="cam1", child="lidar")


@pytest.mark.parametrize("fmt", EXPORT_FORMATS)
def test_cli_export_writes_file(tmp_path: Path, fmt: str, capsys: pytest.CaptureFixture[str]
                                ) -> None:
    res = save_result(_result(), tmp_path / "result.yaml")
    out = tmp_path / f"out.{fmt}"
    assert main(["export", str(res), "--format", fmt, "-o", str(out)]) == 0
    assert out.read_text() == export_text(_result(), fmt)
    assert main(["export", str(res), "--format", fmt]) == 0
    assert capsys.readouterr().out.endswith(export_text(_result(), fmt))


def test_cli_export_missing_result(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["export", str(tmp_path / "nope.yaml"), "--format", "tf"]) == 1
    assert "no such file" in capsys.readouterr().err


@pytest.mark.parametrize("eps", [0.0, 1e-12, 1e-9, 1e-7, 1e-4])
def test_euler_exports_exact_near_gimbal_lock(eps: float) -> None:
    """The usual camera <- lidar rotation has pitch = -90 deg in roll-pitch-yaw: the tf and
    URDF angles must still rebuild T to 1e-12 there and just beside it."""
    import warnings

    R0 = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
    rng = np.random.default_rng(5)
    for _ in range(20):
        T = se3.make_transform(se3.so3_exp(rng.normal(size=3) * eps) @ R0, [0.1, -0.2, 0.05])
        res = CalibrationResult("t", (Extrinsic(T, "cam0", "lidar"),))
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # no gimbal-lock warning either
            tf_text, urdf_text = export_text(res, "tf"), export_text(res, "urdf")
        x, y, z, yaw, pitch, roll = (float(v) for v in _command_tokens(tf_text)[3:9])
        np.testing.assert_allclose(
            se3.make_transform(_fixed_axis_rpy(roll, pitch, yaw), [x, y, z]), T, atol=1e-12)
        origin = ET.fromstring(urdf_text).find("joint/origin")
        assert origin is not None
        r, p, yw = (float(v) for v in origin.get("rpy", "").split())
        np.testing.assert_allclose(_fixed_axis_rpy(r, p, yw), T[:3, :3], atol=1e-12)
