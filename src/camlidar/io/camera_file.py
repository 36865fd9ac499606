"""Camera intrinsics in the files a robot team already has: ROS and Kalibr.

* ROS ``camera_info`` YAML (``camera_calibration``'s ``ost.yaml``, ``camera_info_manager``):
  ``image_width``, ``image_height``, ``camera_matrix: {rows, cols, data}``,
  ``distortion_model`` and ``distortion_coefficients: {data}``. The model of the raw
  (distorted) image, ``K`` and ``D``. The files of a calibrated stereo pair also say how the
  cameras sit (:func:`stereo_rig_from_ros`): ``rectification_matrix`` turns each camera's
  frame into the pair's common rectified orientation, and ``projection_matrix`` places the
  second camera along the baseline (``Tx = -fx' B``).
* Kalibr camchain (``camchain.yaml``): ``cam0``, ``cam1``, ... each with ``camera_model:
  pinhole``, ``intrinsics: [fu, fv, pu, pv]``, ``distortion_model`` (``radtan``: k1 k2 r1 r2,
  OpenCV's k1 k2 p1 p2; ``equidistant``: k1..k4, OpenCV's fisheye) with
  ``distortion_coeffs`` and ``resolution: [width, height]``; from ``cam1`` on
  ``T_cn_cnm1``, which maps camera n-1's points into camera n.

:func:`camera_from_ros` is the one mapping from ROS's distortion models to camlidar's
cameras (the bag reader's ``CameraInfo`` messages use it too).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.geometry.camera import FisheyeCamera, PinholeCamera
from camlidar.io.yaml_file import read_yaml

__all__ = [
    "camera_from_ros",
    "read_camera_file",
    "read_one_camera",
    "rig_from_rectification",
    "stereo_rig_from_ros",
]

F64 = NDArray[np.float64]
Camera = PinholeCamera | FisheyeCamera


def camera_from_ros(K: Any, D: Any, model: str, width: int, height: int, frame: str,
                    where: str, k_name: str = "camera_matrix",
                    d_name: str = "distortion_coefficients") -> Camera:
    """A camera from ROS's ``K`` (9 values), ``D`` and ``distortion_model``:
    ``plumb_bob`` (or empty) and ``rational_polynomial`` give a :class:`PinholeCamera`
    (OpenCV's coefficient order, ROS's too), ``equidistant`` / ``fisheye`` a
    :class:`FisheyeCamera`. ``where`` names the source and ``k_name`` / ``d_name`` the two
    fields in errors (InputFormatError)."""
    k_flat = np.asarray(K, dtype=np.float64).reshape(-1)
    if k_flat.size != 9:
        raise InputFormatError(f"{where}: field {k_name!r} has {k_flat.size} values, not 9")
    Km = k_flat.reshape(3, 3)
    if not (Km[0, 0] > 0 and Km[1, 1] > 0):
        raise InputFormatError(
            f"{where}: field {k_name!r} has focal length fx={Km[0, 0]}, fy={Km[1, 1]}; the "
            "camera is not calibrated (run an intrinsic calibration first)"
        )
    for name, v in (("width", width), ("height", height)):
        if int(v) <= 0:
            raise InputFormatError(f"{where}: the image {name} is {v}")
    Dv = np.asarray(D, dtype=np.float64).reshape(-1)
    if model in ("plumb_bob", "") and Dv.size in (0, 4, 5):
        dist = np.zeros(5)
        dist[: Dv.size] = Dv
        cls: type[PinholeCamera] | type[FisheyeCamera] = PinholeCamera
    elif model == "rational_polynomial" and Dv.size >= 5 and not np.any(Dv[8:]):
        # Up to 14 coefficients are allowed; the thin-prism / tilt ones beyond 8 must be 0.
        dist = np.zeros(8)
        dist[: min(Dv.size, 8)] = Dv[:8]
        cls = PinholeCamera
    elif model in ("equidistant", "fisheye") and Dv.size == 4:
        dist, cls = Dv, FisheyeCamera
    else:
        raise InputFormatError(
            f"{where}: distortion_model {model!r} with {Dv.size} values in field {d_name!r} is "
            "not supported (plumb_bob: 5, rational_polynomial: 8, equidistant: 4)"
        )
    try:
        return cls(Km, dist, int(width), int(height), frame)
    except InputFormatError as exc:
        raise InputFormatError(f"{where}: {exc}") from None


def read_camera_file(path: str | Path, frames: Sequence[str] | None = None
                     ) -> tuple[tuple[Camera, ...], tuple[F64, ...] | None]:
    """The cameras of a ROS ``camera_info`` YAML (one camera) or a Kalibr camchain (one or
    more), told apart by their fields. Returns (cameras, ``T_cam_rig`` per camera from the
    camchain's ``T_cn_cnm1`` chain, the identity first; None from a ROS file). Frames are
    ``frames[i]`` when given, else the camchain's keys (``cam0``, ...) or ``cam0`` for a
    ROS file. Raises InputFormatError naming the file and the field."""
    p = Path(path)
    doc = read_yaml(p, "camera file")
    if not isinstance(doc, Mapping):
        raise InputFormatError(f"{p}: expected a ROS camera_info or a Kalibr camchain mapping")
    if "camera_matrix" in doc:
        return (_ros_camera(doc, p, frames[0] if frames else "cam0"),), None
    keys = sorted((k for k in doc if isinstance(k, str) and k.startswith("cam")
                   and k[3:].isdigit()), key=lambda k: int(k[3:]))
    if not keys:
        raise InputFormatError(
            f"{p}: neither a ROS camera_info file (camera_matrix, distortion_coefficients, "
            "image_width, image_height) nor a Kalibr camchain (cam0, cam1, ...)"
        )
    if keys != [f"cam{i}" for i in range(len(keys))]:
        raise InputFormatError(f"{p}: Kalibr cameras must be cam0, cam1, ... in turn; got {keys}")
    if frames is not None and len(frames) != len(keys):
        raise InputFormatError(f"{p}: {len(keys)} cameras for {len(frames)} frame names")
    cams, Ts = [], [np.eye(4)]
    for i, k in enumerate(keys):
        cams.append(_kalibr_camera(doc[k], f"{p}: {k}", frames[i] if frames else k))
        if i:
            Ts.append(_kalibr_transform(doc[k], f"{p}: {k}") @ Ts[-1])
    return tuple(cams), tuple(Ts)


def read_one_camera(path: str | Path, frame: str, where: str, hint: str) -> Camera:
    """The one camera of a camera file (:func:`read_camera_file`), named ``frame``; a file
    holding several raises InputFormatError ``"{where}: {path} holds N cameras, {hint}"``."""
    cams, _ = read_camera_file(path)
    if len(cams) != 1:
        raise InputFormatError(f"{where}: {path} holds {len(cams)} cameras, {hint}")
    return dataclasses.replace(cams[0], frame=frame)


def _field(d: Mapping[str, Any], key: str, where: str) -> Any:
    if key not in d:
        raise InputFormatError(f"{where}: missing field {key!r}")
    return d[key]


def _ros_camera(doc: Mapping[str, Any], p: Path, frame: str) -> Camera:
    where = f"{p}: ROS camera_info"
    km = _field(doc, "camera_matrix", where)
    dm = _field(doc, "distortion_coefficients", where)
    if not isinstance(km, Mapping) or not isinstance(dm, Mapping):
        raise InputFormatError(f"{where}: camera_matrix and distortion_coefficients need 'data'")
    try:
        return camera_from_ros(
            _field(km, "data", f"{where} camera_matrix"),
            _field(dm, "data", f"{where} distortion_coefficients"),
            str(doc.get("distortion_model", "plumb_bob")),
            int(_field(doc, "image_width", where)), int(_field(doc, "image_height", where)),
            frame, where)
    except (TypeError, ValueError):
        raise InputFormatError(f"{where}: the camera's fields are not numbers") from None


def _kalibr_camera(d: Any, where: str, frame: str) -> Camera:
    if not isinstance(d, Mapping):
        raise InputFormatError(f"{where}: expected a mapping")
    model = str(_field(d, "camera_model", where))
    if model != "pinhole":
        raise InputFormatError(
            f"{where}: camera_model {model!r} is not supported (pinhole, with radtan or "
            "equidistant distortion)")
    try:
        fu, fv, pu, pv = (float(v) for v in _field(d, "intrinsics", where))
        w, h = (int(v) for v in _field(d, "resolution", where))
        coeffs = np.asarray(_field(d, "distortion_coeffs", where), dtype=np.float64)
    except (TypeError, ValueError):
        raise InputFormatError(
            f"{where}: intrinsics (fu fv pu pv), resolution (w h) and distortion_coeffs must be "
            "numbers") from None
    dmodel = str(_field(d, "distortion_model", where))
    # radtan's r1 r2 are OpenCV's p1 p2; equidistant is OpenCV's fisheye model
    ros_model = {"radtan": "plumb_bob", "equidistant": "equidistant", "none": "plumb_bob"}.get(
        dmodel)
    if ros_model is None or (dmodel == "radtan" and coeffs.size != 4):
        raise InputFormatError(
            f"{where}: distortion_model {dmodel!r} with {coeffs.size} coefficients is not "
            "supported (radtan: 4, equidistant: 4, none)")
    K = [[fu, 0.0, pu], [0.0, fv, pv], [0.0, 0.0, 1.0]]
    return camera_from_ros(K, coeffs if dmodel != "none" else [], ros_model, w, h, frame, where,
                           "intrinsics", "distortion_coeffs")


def _kalibr_transform(d: Mapping[str, Any], where: str) -> F64:
    return se3.validate_transform(_field(d, "T_cn_cnm1", where), f"{where}: T_cn_cnm1")


def _ros_matrix(doc: Mapping[str, Any], key: str, shape: tuple[int, int], where: str
                ) -> F64 | None:
    """Field ``key`` of a ROS camera_info (``{rows, cols, data}``) as a ``shape`` array, or
    None when the file has no such field."""
    if key not in doc:
        return None
    m = doc[key]
    try:
        a = np.asarray(m["data"] if isinstance(m, Mapping) else m, dtype=np.float64)
    except (KeyError, TypeError, ValueError):
        raise InputFormatError(f"{where}: field {key!r} is not {shape[0]}x{shape[1]} "
                               "numbers") from None
    if a.size != shape[0] * shape[1] or not np.all(np.isfinite(a)):
        raise InputFormatError(f"{where}: field {key!r} is not {shape[0]}x{shape[1]} "
                               "finite numbers")
    return a.reshape(shape)


def stereo_rig_from_ros(paths: Sequence[str | Path]) -> tuple[F64, ...] | None:
    """``T_cam_rig`` of the cameras of ROS camera_info files from one stereo calibration
    (``camera_calibration``'s stereo ``ost.yaml`` files, or a stereo driver's), camera 0 the
    rig; None when the files carry no stereo geometry (no ``rectification_matrix`` or
    ``projection_matrix``, or as a single camera's: see :func:`rig_from_rectification`).
    Raises InputFormatError as :func:`rig_from_rectification` does.
    """
    rects = []
    for path in paths:
        p = Path(path)
        doc = read_yaml(p, "camera file")
        where = f"{p}: ROS camera_info"
        if not isinstance(doc, Mapping) or "camera_matrix" not in doc:
            return None
        R = _ros_matrix(doc, "rectification_matrix", (3, 3), where)
        P = _ros_matrix(doc, "projection_matrix", (3, 4), where)
        if R is None or P is None:
            return None
        rects.append((R, P, where))
    return rig_from_rectification(rects, ("rectification_matrix", "projection_matrix"))


def rig_from_rectification(rects: Sequence[tuple[F64, F64, str]],
                           names: tuple[str, str]) -> tuple[F64, ...] | None:
    """``T_cam_rig`` (4, 4) of each camera of one rectified stereo set, camera 0 the rig, from
    each camera's ROS rectification ``R`` (3, 3) and projection ``P`` (3, 4), given as
    ``(R, P, where)`` with ``where`` naming the camera in messages and ``names`` the two
    fields as the source spells them (a file's ``rectification_matrix``, a message's ``R``).

    ROS's ``R_i`` turns camera i's points into the pair's rectified orientation, and
    ``P_i = K' [I | t_i]`` with ``t_i`` the rectified camera 0's origin in rectified camera
    i (``t = (-B, 0, 0)`` for a right camera ``B`` to the right). So
    ``p_i = R_i^T (R_0 p_0 + t_i)``: ``T_cami_cam0 = [R_i^T R_0 | R_i^T t_i]``.

    None when the set says nothing about a rig: an ``R`` or ``P`` all zeros (an uncalibrated
    driver's), or every projection without a translation (single cameras'). Raises
    InputFormatError when it is not one rectified set: camera 0's projection with a
    translation (cameras out of turn), projections with different ``K'``, or a
    rectification that is no rotation.
    """
    r_name, p_name = names
    if any(not np.any(R) or not np.any(P) for R, P, _ in rects):
        return None
    for R, _, where in rects:
        if not (np.allclose(R.T @ R, np.eye(3), atol=1e-6) and np.linalg.det(R) > 0):
            raise InputFormatError(f"{where}: {r_name} is not a rotation")
    (_, P0, where0), others = rects[0], rects[1:]
    K0 = P0[:, :3]
    if not (K0[0, 0] > 0 and K0[1, 1] > 0 and K0[2, 2] == 1.0):
        raise InputFormatError(f"{where0}: {p_name} has no rectified camera matrix "
                               "(fx', fy' > 0, last row 0 0 1 t)")
    t = [np.linalg.solve(K0, P[:, 3]) for _, P, _ in rects]
    if not any(np.any(ti != 0.0) for ti in t):
        return None  # each a single camera's: no baseline between them
    if np.any(t[0] != 0.0):
        raise InputFormatError(
            f"{where0}: {p_name} of camera 0 has a translation ({P0[0, 3]:g}, {P0[1, 3]:g}): "
            "give the reference (left) camera first")
    for _, P, where in others:
        if not np.allclose(P[:, :3], K0, rtol=1e-9, atol=1e-9):
            raise InputFormatError(
                f"{where}: {p_name}'s camera matrix differs from camera 0's "
                f"({where0}): not one rectified stereo set")
    out = [np.eye(4)]
    for (R, _, _), ti in zip(others, t[1:], strict=True):
        T = np.eye(4)
        T[:3, :3] = R.T @ rects[0][0]
        T[:3, 3] = R.T @ ti
        out.append(T)
    return tuple(out)
