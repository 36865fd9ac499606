"""What the own-files tests write as a user's recorder would: a camera's ROS camera_info."""

from __future__ import annotations

import numpy as np
import yaml

from camlidar.geometry.camera import PinholeCamera


def ros_camera_info(cam: PinholeCamera) -> str:
    """``cam`` as a ROS ``camera_info`` YAML (``plumb_bob``: its k1 k2 p1 p2 k3)."""
    dist = np.asarray(cam.dist, dtype=np.float64)
    assert isinstance(cam, PinholeCamera) and not np.any(dist[5:])
    return yaml.safe_dump({
        "image_width": cam.width, "image_height": cam.height,
        "camera_matrix": {"rows": 3, "cols": 3, "data": np.asarray(cam.K).reshape(-1).tolist()},
        "distortion_model": "plumb_bob",
        "distortion_coefficients": {"rows": 1, "cols": 5,
                                    "data": np.r_[dist, np.zeros(5)][:5].tolist()}})
