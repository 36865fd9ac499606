"""What the own-files tests write as a user's recorder would: a camera's ROS camera_info,
and a stereo pair's as ROS's stereo calibration writes them."""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
import yaml

from camlidar.geometry.camera import PinholeCamera


def _ros_matrix(a: Any) -> dict[str, Any]:
    m = np.asarray(a, dtype=np.float64)
    return {"rows": m.shape[0], "cols": m.shape[1], "data": m.reshape(-1).tolist()}


def ros_camera_info(cam: PinholeCamera, R: Any = None, P: Any = None) -> str:
    """``cam`` as a ROS ``camera_info`` YAML (``plumb_bob``: its k1 k2 p1 p2 k3), with the
    ``rectification_matrix`` ``R`` and ``projection_matrix`` ``P`` when given."""
    dist = np.asarray(cam.dist, dtype=np.float64)
    assert isinstance(cam, PinholeCamera) and not np.any(dist[5:])
    doc: dict[str, Any] = {
        "image_width": cam.width, "image_height": cam.height,
        "camera_matrix": _ros_matrix(cam.K),
        "distortion_model": "plumb_bob",
        "distortion_coefficients": _ros_matrix(np.r_[dist, np.zeros(5)][:5][None])}
    if R is not None:
        doc["rectification_matrix"] = _ros_matrix(R)
    if P is not None:
        doc["projection_matrix"] = _ros_matrix(P)
    return yaml.safe_dump(doc)


def stereo_camera_infos(cam0: PinholeCamera, cam1: PinholeCamera, T_cam1_cam0: Any
                        ) -> tuple[str, str]:
    """The two cameras' ROS camera_info YAMLs with the rectification of their stereo
    calibration (OpenCV's ``stereoRectify``, whose R1 R2 P1 P2 are ROS's R and P), camera 0
    the reference; the cameras must share their image size."""
    assert (cam0.width, cam0.height) == (cam1.width, cam1.height)
    T = np.asarray(T_cam1_cam0, dtype=np.float64)
    R1, R2, P1, P2, *_ = cv2.stereoRectify(
        np.asarray(cam0.K, dtype=np.float64), np.asarray(cam0.dist, dtype=np.float64)[:5],
        np.asarray(cam1.K, dtype=np.float64), np.asarray(cam1.dist, dtype=np.float64)[:5],
        (cam0.width, cam0.height), T[:3, :3], T[:3, 3].reshape(3, 1), alpha=0)
    return ros_camera_info(cam0, R1, P1), ros_camera_info(cam1, R2, P2)
