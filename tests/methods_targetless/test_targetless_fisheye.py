"""Targetless costs on a fisheye camera: resampled into a pinhole, then calibrated as usual."""

from __future__ import annotations

import numpy as np
import pytest

from camlidar.costs.scan_image_cost import _pinhole_image
from camlidar.data.scan_image import ScanImageFrame, ScanImageObservations
from camlidar.geometry import se3
from camlidar.geometry.camera import FisheyeCamera, PinholeCamera
from camlidar.methods.registry import get_method, resolve_config
from camlidar.sim.camera_sim import render
from camlidar.sim.lidar_sim import SpinningLidarModel
from camlidar.sim.scene import room_scene
from camlidar.sim.spinning_lidar import kitti_mount

# An equidistant lens of about 150 degrees across the 320-px width.
FISHEYE = FisheyeCamera(
    np.array([[122.0, 0.0, 160.0], [0.0, 122.0, 120.0], [0.0, 0.0, 1.0]]),
    np.array([0.02, -0.005, 0.0, 0.0]),
    320,
    240,
    "cam0",
)


@pytest.fixture(scope="module")
def garage():  # type: ignore[no-untyped-def]
    """Four stops in a garage (near walls: translation observable), fisheye images."""
    rng = np.random.default_rng(5)
    model = SpinningLidarModel.hdl64e(reflectivity_sigma=0.03)
    T_lidar_cam = kitti_mount(rng)
    world = room_scene(rng, size=(24.0, 10.0, 3.2), n_boxes=14, checker_posters=0)
    frames = []
    for k, yaw in enumerate((0.3, 1.9, -1.2, 3.0)):
        T_world_lidar = se3.transform_from_xyz_rpy([-4.0 + 2.5 * k, 0.5 - 0.4 * k, 1.4, 0, 0, yaw])
        cloud = model.scan(world, T_world_lidar, rng, stamp=0.1 * k)
        img, _ = render(
            world, FISHEYE, T_world_lidar @ T_lidar_cam, noise_sigma=0.01, rng=rng,
            supersample=2, light_dir_world=np.r_[0.3, -0.2, 1.0],
        )
        frames.append(ScanImageFrame(cloud, (img,), f"{k:04d}"))
    T_cam_lidar = se3.inverse(T_lidar_cam)
    nominal = se3.se3_exp(np.r_[0.03, -0.02, 0.02, np.radians([1.0, -0.8, 0.6])]) @ T_cam_lidar
    obs = ScanImageObservations((FISHEYE,), (np.eye(4),), tuple(frames), model.frame, nominal)
    return obs, T_cam_lidar, world, T_lidar_cam


def test_fisheye_image_is_resampled_into_the_pinhole_it_reports(garage) -> None:  # type: ignore[no-untyped-def]
    _, _, world, T_lidar_cam = garage
    T_world_cam = se3.transform_from_xyz_rpy([0.0, 0.0, 1.4, 0, 0, 0.7]) @ T_lidar_cam
    fish, _ = render(world, FISHEYE, T_world_cam, supersample=2)
    grey, K_pin = _pinhole_image(FISHEYE, fish.grey())
    assert grey.shape == (240, 320) and K_pin[0, 0] < FISHEYE.K[0, 0] * 1.5
    truth, _ = render(world, PinholeCamera(K_pin, np.zeros(5), 320, 240, "cam0"), T_world_cam,
                      supersample=2)
    wrong, _ = render(world, PinholeCamera(FISHEYE.K, np.zeros(5), 320, 240, "cam0"),
                      T_world_cam, supersample=2)
    err = float(np.mean(np.abs(grey - truth.grey())))
    # Resampling blurs edges a little; reading the fisheye as a pinhole of its own K is far off.
    # Measured 0.017 against 0.21 for the wrong reading.
    assert err < 0.025, err
    assert float(np.mean(np.abs(grey - wrong.grey()))) > 5 * err


def test_mi_calibrates_a_fisheye_camera(garage) -> None:  # type: ignore[no-untyped-def]
    obs, T_true, _, _ = garage
    m = get_method("mi")
    res = m.calibrate(obs, resolve_config(m, {}), None)
    d = se3.se3_log(res.primary.T @ se3.inverse(T_true))
    rot, trans = float(np.degrees(np.linalg.norm(d[3:]))), float(np.linalg.norm(d[:3]))
    start = se3.se3_log(obs.nominal @ se3.inverse(T_true))
    assert np.degrees(np.linalg.norm(start[3:])) > 1.0 and np.linalg.norm(start[:3]) > 0.03
    assert rot < 0.2 and trans < 0.02, (rot, trans)
