"""Scenario ``motion-lrf``: a robot with a floor-parallel LRF and a camera moving in a room.

The robot (frame ``base``: x forward, y left, z up, on the floor) carries

* an LRF 0.45 m above the floor, scan plane parallel to it (``T_base_lrf`` a translation),
* a camera 1.1 m up looking forward, tilted down a little (``T_base_cam0``),

so the truth is ``T_cam0_lrf = inv(T_base_cam0) @ T_base_lrf``. It drives through a
textured room (:func:`camlidar.sim.scene.room_scene`, plus furniture along the walls for
depth variation) along a smooth planar path (x, y, yaw: the camera height is then
unobservable from the motions) or a general 3D path (a hand-held rig: every parameter
observable). Each step records an image, a scan, noisy odometry of the LRF, and, unless
switched off, the two sensors' ego-motions with measurement noise (what visual odometry and
scan matching done elsewhere would deliver).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from camlidar.data.extrinsic import Extrinsic
from camlidar.data.motion_lrf import MotionLrfObservations
from camlidar.data.result import CalibrationResult
from camlidar.data.sensors import Image
from camlidar.data.trajectory import Trajectory
from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.geometry.camera import PinholeCamera
from camlidar.sim.camera_sim import render
from camlidar.sim.lidar_sim import LrfModel
from camlidar.sim.noise import perturb_pose
from camlidar.sim.registry import Option, Scenario, SimulatedDataset, register_scenario
from camlidar.sim.scene import Scene, box, room_scene
from camlidar.sim.textures import NoiseTexture
from camlidar.sim.trajectories import general_motion, planar_motion

__all__ = ["T_BASE_CAM0", "T_BASE_LRF", "motion_lrf_scene", "simulate_motion_lrf"]

Array = NDArray[np.float64]

ROOM_SIZE = (8.0, 6.0, 3.0)

T_BASE_LRF = se3.make_transform(np.eye(3), [0.15, 0.0, 0.45])
# Optical axes in the base frame: x right = -y_base, y down = -z_base, z forward = x_base;
# then tilted 8 deg down and turned 3 deg left, as a camera bolted on a mast would be.
_R_BASE_OPT = np.column_stack([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
T_BASE_CAM0 = se3.make_transform(
    se3.so3_exp([0.0, 0.0, math.radians(3.0)]) @ se3.so3_exp([0.0, math.radians(8.0), 0.0])
    @ _R_BASE_OPT,
    [0.05, 0.02, 1.10],
)


def motion_lrf_scene(rng: np.random.Generator, complexity: str, texture: str) -> Scene:
    """The room: ``complexity`` simple (bare walls) or complex (furniture along the walls);
    ``texture`` good or little (low-contrast walls)."""
    if complexity not in ("simple", "complex"):
        raise InputFormatError(f"complexity: 'simple' or 'complex', got {complexity!r}")
    if texture not in ("good", "little"):
        raise InputFormatError(f"texture: 'good' or 'little', got {texture!r}")
    scene = room_scene(rng, size=ROOM_SIZE, n_boxes=0, checker_posters=2)
    if complexity == "complex":
        # Furniture stands in a band along the walls, outside the robot's path, so it adds
        # depth variation to both sensors without blocking the way.
        sx, sy = 0.5 * ROOM_SIZE[0], 0.5 * ROOM_SIZE[1]
        parts = [scene]
        sid = 100
        for k in range(10):
            size = rng.uniform([0.4, 0.4, 0.6], [0.9, 0.9, 1.8])
            side = k % 4
            u = float(rng.uniform(-0.8, 0.8))
            margin = 0.45 + 0.5 * float(size.max())
            x, y = ((sx - margin, u * (sy - 1.0)), (-(sx - margin), u * (sy - 1.0)),
                    (u * (sx - 1.0), sy - margin), (u * (sx - 1.0), -(sy - margin)))[side]
            tex = NoiseTexture(int(rng.integers(1, 2**31)), scale=float(rng.uniform(0.05, 0.3)),
                               contrast=0.9)
            T = se3.transform_from_xyz_rpy([x, y, 0.5 * size[2], 0.0, 0.0,
                                            float(rng.uniform(-0.5, 0.5))])
            parts.append(box(T, size, tex, sid))
            sid += 1
        scene = Scene.merge(*parts)
    if texture == "little":
        faint = tuple(
            NoiseTexture(int(rng.integers(1, 2**31)), scale=2.0, contrast=0.08, octaves=2)
            for _ in scene.textures
        )
        scene = Scene(scene.triangles, scene.uv, scene.texture_index, scene.surface_id, faint)
    return scene


def _odometry(B_true: Array, stamps: Array, sigma: float, planar: bool,
              rng: np.random.Generator) -> Trajectory:
    """LRF poses integrated from per-step motions with noise (drifting, like wheel odometry)."""
    poses = np.empty((B_true.shape[0] + 1, 4, 4))
    poses[0] = np.eye(4)
    for k, B in enumerate(B_true):
        if planar:
            e = np.array([rng.normal(0, sigma), rng.normal(0, sigma), 0.0, 0.0, 0.0,
                          rng.normal(0, sigma)])
            noisy = se3.transform_from_xyz_rpy(se3.xyz_rpy_from_transform(B) + e)
        else:
            noisy = perturb_pose(B, sigma, sigma, rng)
        poses[k + 1] = poses[k] @ noisy
    return Trajectory(stamps, poses, world="odom", body="lrf")


def simulate_motion_lrf(
    seed: int = 0,
    motion: str = "general",
    steps: int = 30,
    rate_hz: float = 3.0,
    odometry_noise: float = 0.01,
    motion_noise_deg: float = 0.05,
    motion_noise_m: float = 0.002,
    given_motions: bool = True,
    images: bool = True,
    complexity: str = "complex",
    texture: str = "good",
    image_noise: float = 0.01,
    range_noise: float = 0.01,
    rotation_amplitude_deg: float = 30.0,
    supersample: int = 1,
) -> SimulatedDataset:
    """Simulate a motion sequence; see the module docstring and the scenario options.

    ``supersample`` = k renders each pixel as the mean of k x k rays on a regular grid
    over it (:func:`camlidar.sim.camera_sim.render`), as a real pixel integrates the light
    over its area; 1 (the default) casts one ray through the pixel centre, which point
    samples the texture. The random stream does not depend on k (the image noise is drawn
    per pixel), so the scans, motions and noise are the same draws for every k.
    """
    if motion not in ("planar", "general"):
        raise InputFormatError(f"motion: 'planar' or 'general', got {motion!r}")
    if steps < 3:
        raise InputFormatError(f"steps: need at least 3 poses, got {steps}")
    for name, v in (("odometry_noise", odometry_noise), ("motion_noise_deg", motion_noise_deg),
                    ("motion_noise_m", motion_noise_m), ("image_noise", image_noise),
                    ("range_noise", range_noise),
                    ("rotation_amplitude_deg", rotation_amplitude_deg)):
        if not (v >= 0 and math.isfinite(v)):
            raise InputFormatError(f"{name}: must be a non-negative number, got {v}")
    if (isinstance(supersample, bool) or not isinstance(supersample, (int, float, np.integer))
            or not (math.isfinite(supersample) and supersample >= 1
                    and int(supersample) == supersample)):
        raise InputFormatError(
            "supersample: expected a whole number >= 1 (rays per pixel side), got "
            f"{supersample!r}")
    rng = np.random.default_rng(seed)
    scene = motion_lrf_scene(rng, complexity, texture)
    if motion == "planar":
        traj = planar_motion(rng, steps, rate_hz=rate_hz, radius=1.2, max_yaw_deg=90.0,
                             max_hz=0.1)
    else:
        # A hand-held rig: the base wanders about a point 0.6 m up, rotating about all axes.
        traj = general_motion(rng, steps, rate_hz=rate_hz, radius=0.6,
                              max_angle_deg=rotation_amplitude_deg, max_hz=0.25,
                              center=(0.0, 0.0, 0.6))
    T_world_lrf = traj.T_world_body @ T_BASE_LRF
    T_world_cam = traj.T_world_body @ T_BASE_CAM0
    camera = PinholeCamera(np.array([[260.0, 0.0, 160.0], [0.0, 260.0, 120.0],
                                     [0.0, 0.0, 1.0]]), np.zeros(5), 320, 240, "cam0")
    lrf = LrfModel(fov_deg=180.0, step_deg=1.0, range_sigma=range_noise, max_range=15.0,
                   min_range=0.1, frame="lrf")
    scans = tuple(lrf.scan(scene, T_world_lrf[k], rng, stamp=float(traj.stamps[k]))
                  for k in range(steps))
    imgs: tuple[Image, ...] = ()
    if images:
        light = np.array([0.3, -0.2, 1.0])
        imgs = tuple(
            render(scene, camera, T_world_cam[k], light_dir_world=light, ambient=0.6,
                   noise_sigma=image_noise, rng=rng, stamp=float(traj.stamps[k]),
                   supersample=int(supersample))[0]
            for k in range(steps)
        )
    A_true = np.array([se3.inverse(T_world_cam[k]) @ T_world_cam[k + 1] for k in range(steps - 1)])
    B_true = np.array([se3.inverse(T_world_lrf[k]) @ T_world_lrf[k + 1]
                       for k in range(steps - 1)])
    sr = math.radians(motion_noise_deg)
    A_meas = B_meas = None
    if given_motions:
        A_meas = np.array([perturb_pose(A, motion_noise_m, sr, rng) for A in A_true])
        B_meas = np.array([perturb_pose(B, motion_noise_m, sr, rng) for B in B_true])
    odo = _odometry(B_true, traj.stamps, odometry_noise, motion == "planar", rng)
    obs = MotionLrfObservations(
        camera=camera, images=imgs, scans=scans, camera_motions=A_meas, laser_motions=B_meas,
        odometry=odo, camera_frame="cam0", lrf_frame="lrf",
    )
    X = se3.inverse(T_BASE_CAM0) @ T_BASE_LRF
    truth = CalibrationResult("truth", (Extrinsic(X, "cam0", "lrf"),))
    meta = {"T_base_lrf": T_BASE_LRF.tolist(), "T_base_cam0": T_BASE_CAM0.tolist(),
            "camera_height_above_lrf_m": float(-(X[:3, :3].T @ X[:3, 3])[2])}
    return SimulatedDataset("motion-lrf", obs, truth, meta)


register_scenario(
    Scenario(
        name="motion-lrf",
        summary="robot with a floor-parallel 2D LRF and a camera moving through a textured room",
        options=(
            Option("motion", str, "general",
                   "general (6-DoF, hand-held rig) or planar (x, y, yaw: camera height "
                   "unobservable)"),
            Option("steps", int, 30, "number of poses (images and scans)"),
            Option("rate_hz", float, 3.0, "frames per second along the path"),
            Option("odometry_noise", float, 0.01,
                   "odometry noise per step: metres and radians (std)"),
            Option("motion_noise_deg", float, 0.05, "rotation noise of the given ego-motions"),
            Option("motion_noise_m", float, 0.002, "translation noise of the given ego-motions"),
            Option("given_motions", bool, True,
                   "store camera and laser ego-motions (truth + noise) in the dataset"),
            Option("images", bool, True, "render camera images"),
            Option("complexity", str, "complex", "simple (bare room) or complex (furniture)"),
            Option("texture", str, "good", "good or little (low-contrast) texture"),
            Option("image_noise", float, 0.01, "image noise std (intensity 0..1)"),
            Option("range_noise", float, 0.01, "LRF range noise std, metres"),
            Option("rotation_amplitude_deg", float, 30.0,
                   "general motion: peak rotation of the rig about each axis, degrees"),
            Option("supersample", int, 1,
                   "rays per pixel side, averaged (1: one ray through each pixel centre, "
                   "which point samples the texture; 2-3 integrate it over the pixel)"),
        ),
        simulate=simulate_motion_lrf,
        quick={"steps": 10},
    )
)
