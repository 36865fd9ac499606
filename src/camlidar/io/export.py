"""Extrinsics in the formats other tools read: tf, tf2, URDF, Kalibr, KITTI, JSON.

Every format writes the same transform ``T_parent_child`` (it maps child-frame points into the
parent frame, ``p_parent = T_parent_child @ p_child``), which is also what ROS calls "the
transform from ``parent`` to ``child``": the pose of the child frame in the parent frame.
Each output states that direction in a comment or a field, with the frame names.

* ``tf``: ROS 1 ``static_transform_publisher x y z yaw pitch roll parent child``. Note the
  argument order yaw-pitch-roll; ``tf`` builds the rotation with ``setRPY(roll, pitch, yaw)``,
  the fixed-axis convention ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)`` camlidar's ``xyz_rpy``
  also uses, so the three angles are camlidar's, reordered.
* ``tf2``: ROS 2 ``static_transform_publisher --x .. --qx .. --frame-id parent
  --child-frame-id child`` with a quaternion, which has no Euler-order pitfalls.
* ``urdf``: a fixed joint whose ``<origin xyz rpy>`` is ``T_parent_child``; URDF's ``rpy`` is
  roll about the fixed x axis, then pitch about fixed y, then yaw about fixed z, i.e. again
  ``Rz(yaw) @ Ry(pitch) @ Rx(roll)``.
* ``kalibr``: Kalibr's camchain style, ``T_a_b`` maps b into a (Kalibr's ``T_cam_imu`` maps IMU
  points into the camera, ``T_cn_cnm1`` maps camera n-1 into camera n), so camlidar's matrix is
  written unchanged under the name ``T_cam_lidar``.
  A result with a camera–lidar clock offset (``estimate_clock_offset``) adds Kalibr's
  ``timeshift_cam_<sensor>`` (seconds, ``t_sensor = t_cam + timeshift``, as Kalibr's
  ``timeshift_cam_imu``) when the transform links a camera and the lidar.
* ``kitti``: ``Tr_velo_to_cam: r11 r12 r13 tx r21 ... tz``, the top 3x4 block row-major, with
  ``x_cam = Tr_velo_to_cam @ x_velo``: KITTI's "velo to cam" reads from-to, the same matrix.
* ``json``: everything, for scripts (with ``clock_offset_s`` and its sigma when estimated,
  and ``rolling_shutter_s`` when the result has a readout: ``rolling_shutter_estimated``
  says whether it was given or estimated, ``rolling_shutter_sigma_s`` is an estimate's
  sigma).

Floats are written with ``repr``: the shortest text that reads back to the same double, so
the matrix rebuilt from any of these outputs matches the result to rounding of the Euler or
quaternion conversion (~1e-16).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

import numpy as np

from camlidar.data.extrinsic import Extrinsic
from camlidar.data.result import CalibrationResult
from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.io.atomic import write_text_atomic

__all__ = ["EXPORT_FORMATS", "export_text", "select_extrinsic", "write_export"]

EXPORT_FORMATS: tuple[str, ...] = ("tf", "tf2", "urdf", "kalibr", "kitti", "json")


def _num(v: float) -> str:
    """Shortest round-tripping text of a float; ``-0.0`` is written ``0.0``."""
    f = float(v)
    if not np.isfinite(f):
        raise InputFormatError(f"export: non-finite number {f}")
    return repr(f + 0.0)


def select_extrinsic(
    result: CalibrationResult, parent: str | None = None, child: str | None = None
) -> Extrinsic:
    """The extrinsic to export: ``T_parent_child`` if both frames are given, else the primary.

    A result holding ``T_cam0_lidar`` also exports ``T_lidar_cam0`` (inverted exactly).
    """
    if (parent is None) != (child is None):
        raise InputFormatError("export: give both --parent and --child, or neither")
    if parent is None or child is None:
        return result.primary
    if parent == child:
        raise InputFormatError(f"export: parent and child are the same frame {parent!r}")
    return result.get(parent, child)


def _direction(e: Extrinsic) -> str:
    return (
        f"T_{e.parent}_{e.child} maps {e.child}-frame points into the {e.parent} frame "
        f"(p_{e.parent} = T @ p_{e.child}); equivalently the pose of {e.child} in {e.parent}, "
        f"the ROS transform from {e.parent} (parent) to {e.child} (child)"
    )


def _role(frame: str) -> str:
    """Kalibr names matrices by sensor role (cam, imu ...), not by frame number."""
    return "cam" if frame.lower().startswith("cam") else frame


def _tf(e: Extrinsic) -> str:
    x, y, z, roll, pitch, yaw = e.xyz_rpy()
    args = " ".join(_num(v) for v in (x, y, z, yaw, pitch, roll))
    return (
        "# ROS 1: static_transform_publisher x y z yaw pitch roll frame_id child_frame_id\n"
        f"# {_direction(e)}.\n"
        "# Angles in radians, R = Rz(yaw) Ry(pitch) Rx(roll) (tf setRPY); note the order "
        "yaw pitch roll.\n"
        f"rosrun tf2_ros static_transform_publisher {args} {e.parent} {e.child}\n"
    )


def _tf2(e: Extrinsic) -> str:
    t = e.t
    q = e.quaternion_xyzw()
    parts = [f"--{k} {_num(v)}" for k, v in zip(("x", "y", "z"), t, strict=True)]
    parts += [f"--{k} {_num(v)}" for k, v in zip(("qx", "qy", "qz", "qw"), q, strict=True)]
    return (
        "# ROS 2: static_transform_publisher with named arguments (quaternion x y z w).\n"
        f"# {_direction(e)}.\n"
        "ros2 run tf2_ros static_transform_publisher " + " ".join(parts)
        + f" --frame-id {e.parent} --child-frame-id {e.child}\n"
    )


def _urdf(e: Extrinsic) -> str:
    x, y, z, roll, pitch, yaw = e.xyz_rpy()
    xyz = " ".join(_num(v) for v in (x, y, z))
    rpy = " ".join(_num(v) for v in (roll, pitch, yaw))
    name = quoteattr(f"{e.parent}_to_{e.child}")
    p, c = quoteattr(e.parent), quoteattr(e.child)
    return (
        '<?xml version="1.0"?>\n'
        f"<!-- {_direction(e)}.\n"
        "     origin rpy: roll about fixed x, then pitch about fixed y, then yaw about fixed z,\n"
        "     R = Rz(yaw) Ry(pitch) Rx(roll); metres and radians. Copy the joint into your\n"
        "     robot description. -->\n"
        '<robot name="camlidar_calibration">\n'
        f"  <link name={p}/>\n"
        f"  <link name={c}/>\n"
        f'  <joint name={name} type="fixed">\n'
        f"    <parent link={p}/>\n"
        f"    <child link={c}/>\n"
        f'    <origin xyz="{xyz}" rpy="{rpy}"/>\n'
        "  </joint>\n"
        "</robot>\n"
    )


def _matrix_rows(T: np.ndarray, indent: str) -> str:
    return "".join(
        f"{indent}- [" + ", ".join(_num(v) for v in row) + "]\n" for row in T
    )


def _clock_offset(result: CalibrationResult) -> tuple[float, float | None] | None:
    """(seconds, sigma seconds or None) of an estimated camera-lidar clock offset, or None."""
    clock = result.clock_offset_ms()
    if clock is None:
        return None
    return clock[0] / 1000.0, None if clock[1] is None else clock[1] / 1000.0


def _kalibr(e: Extrinsic, clock: tuple[float, float | None] | None) -> str:
    key = f"T_{_role(e.parent)}_{_role(e.child)}"
    text = (
        "# Kalibr-style extrinsic. Kalibr names a matrix T_a_b when it maps b-frame points into\n"
        "# frame a: T_cam_imu maps IMU points into the camera, T_cn_cnm1 maps camera n-1 into\n"
        f"# camera n. Here {key} = {_direction(e)}.\n"
        f"{e.parent}:\n"
        f"  {key}:\n"
        + _matrix_rows(e.T, "  ")
        + f"  parent_frame: {e.parent}\n"
        f"  child_frame: {e.child}\n"
    )
    roles = (_role(e.parent), _role(e.child))
    if clock is not None and roles.count("cam") == 1:
        # the offset is between the cameras' clock and the lidar's, whichever way the
        # transform is written
        other = roles[1] if roles[0] == "cam" else roles[0]
        sigma = "" if clock[1] is None else f", 1-sigma {_num(clock[1])} s"
        text += (f"  # t_{other} = t_cam + timeshift_cam_{other} (seconds{sigma}; "
                 "camlidar's clock_offset)\n"
                 f"  timeshift_cam_{other}: {_num(clock[0])}\n")
    return text


def _kitti(e: Extrinsic) -> str:
    if _role(e.child) == "cam" and _role(e.parent) != "cam":
        raise InputFormatError(
            f"export kitti: Tr_velo_to_cam maps laser points into the camera, but "
            f"{e.name} maps camera points into {e.parent!r}; export with --parent "
            f"{e.child} --child {e.parent}"
        )
    nums = " ".join(_num(v) for v in e.T[:3].reshape(-1))
    # The comment line holds a colon on purpose: KITTI readers split each line at the first
    # ':' and skip values that are not numbers, but fail on lines without one.
    return (
        f"# direction: x_{e.parent} = Tr_velo_to_cam @ x_{e.child}, "
        f"velo = {e.child}, cam = {e.parent}, 3x4 [R|t] row-major, metres\n"
        f"Tr_velo_to_cam: {nums}\n"
    )


def _json(e: Extrinsic, result: CalibrationResult) -> str:
    sigma = e.sigma()
    doc: dict[str, Any] = {
        "direction": _direction(e),
        "parent": e.parent,
        "child": e.child,
        "T_parent_child": e.T.tolist(),
        "xyz_rpy": e.xyz_rpy().tolist(),
        "quaternion_xyzw": e.quaternion_xyzw().tolist(),
        "covariance": None if e.covariance is None else e.covariance.tolist(),
        "sigma_rho_phi": None if sigma is None else sigma.tolist(),
        "convention": se3.CONVENTION,
        "method": result.method,
    }
    clock = _clock_offset(result)
    if clock is not None:
        doc["clock_offset_s"] = clock[0]
        doc["clock_offset_sigma_s"] = clock[1]
        doc["clock_offset_convention"] = ("an image stamped s by the camera was taken at "
                                          "lidar time s + clock_offset_s")
    readout = result.rolling_shutter_s()
    if readout > 0.0:  # given to the method, or estimated with the pose
        estimate = result.rolling_shutter_estimate_ms()
        doc["rolling_shutter_s"] = readout
        doc["rolling_shutter_estimated"] = estimate is not None
        if estimate is not None:
            doc["rolling_shutter_sigma_s"] = (None if estimate[1] is None
                                              else estimate[1] / 1000.0)
        doc["rolling_shutter_convention"] = ("row v of an H-row image exposed v * "
                                             "rolling_shutter_s / H after the image's time")
    return json.dumps(doc, indent=2) + "\n"


def export_text(
    result: CalibrationResult,
    fmt: str,
    parent: str | None = None,
    child: str | None = None,
) -> str:
    """Text of ``T_parent_child`` (default: the result's primary extrinsic) in format ``fmt``."""
    if fmt not in EXPORT_FORMATS:
        raise InputFormatError(
            f"export format {fmt!r} is not one of {', '.join(EXPORT_FORMATS)}"
        )
    e = select_extrinsic(result, parent, child)
    for name in (e.parent, e.child):
        if not name or any(ch.isspace() for ch in name):
            raise InputFormatError(f"export: frame name {name!r} must be non-empty, no spaces")
    if fmt == "json":
        return _json(e, result)
    if fmt == "kalibr":
        return _kalibr(e, _clock_offset(result))
    return {"tf": _tf, "tf2": _tf2, "urdf": _urdf, "kitti": _kitti}[fmt](e)


def write_export(text: str, path: str | Path) -> Path:
    """Write exported text to ``path`` atomically."""
    return write_text_atomic(path, text)
