"""Scenario ``pushbroom-rig``: a car with a forward stereo pair and a rear push-broom LRF.

The vehicle (frame ``base``: origin on the ground under the rear axle, x forward, y left,
z up) drives down a textured street: by default :func:`urban_street` (its lane in a narrow
city street with parked cars, kerbs and facades within ~10 m), or the wide, open
:func:`~camlidar.sim.scene.street_scene` (option ``street="open"``). Mounting:

* ``cam0`` / ``cam1``: a forward stereo pair 1.55 m up at the front (x = 1.7 m), baseline
  0.24 m (``cam1`` to the right of ``cam0``), pitched 18 deg down.
* ``lrf``: a SICK LMS151-like 2D LRF at the rear (x = -0.4 m, z = 1.5 m) whose 270 deg scan
  plane is near-vertical, across the car, tilted back 9 deg; the centre of its field of view
  points down, so it sweeps the road and the facades behind the car.

The cameras and the LRF never see the same place at the same time; the swathe the LRF
sweeps out along the trajectory is what overlaps the images (as in Oxford's RobotCar).
Truth: ``T_cam0_lrf`` and ``T_cam1_lrf``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from camlidar.data.extrinsic import Extrinsic
from camlidar.data.pushbroom import PushbroomDrive, PushbroomObservations
from camlidar.data.result import CalibrationResult
from camlidar.data.rig import CameraRig
from camlidar.data.sensors import Image
from camlidar.data.trajectory import Trajectory
from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.geometry.camera import PinholeCamera
from camlidar.sim.camera_sim import check_image_size, render
from camlidar.sim.lidar_sim import LrfModel, pushbroom_scans
from camlidar.sim.noise import perturb_pose
from camlidar.sim.registry import Option, Scenario, SimulatedDataset, register_scenario
from camlidar.sim.scene import Scene, box, quad, street_scene
from camlidar.sim.textures import (
    CheckerTexture,
    ConstantTexture,
    NoiseTexture,
    StripeTexture,
    Texture,
)
from camlidar.sim.trajectories import vehicle_drive

__all__ = ["SCENARIO", "STREETS", "mount_transforms", "simulate", "urban_street"]

Array = NDArray[np.float64]

# Sun high in the sky, from the front left: walls and road get different shading.
_SUN = np.array([0.4, 0.3, 1.0]) / np.linalg.norm([0.4, 0.3, 1.0])
_POSE_RATE_HZ = 200.0
STREETS = ("urban", "open")
# Lateral wander of the drive (amplitude of vehicle_drive): within its lane in the urban
# street, a broad open street lets it drift further.
_WANDER_M = {"urban": 0.3, "open": 0.8}


def _pose(x: float, y: float, z: float, yaw: float = 0.0) -> Array:
    return se3.transform_from_xyz_rpy([x, y, z, 0.0, 0.0, yaw])


def _noise(rng: np.random.Generator, scale: tuple[float, float], contrast: tuple[float, float],
           mean: float) -> NoiseTexture:
    return NoiseTexture(int(rng.integers(0, 2**62)), scale=float(rng.uniform(*scale)),
                        contrast=float(rng.uniform(*contrast)), mean=mean)


def _parked_car(rng: np.random.Generator, x: float, y: float, length: float, sid: int) -> Scene:
    """A car as a body on 0.2 m of ground clearance and a darker glazed cabin on top."""
    yaw = float(rng.normal(0.0, 0.02))
    body = _noise(rng, (0.2, 0.5), (0.3, 0.6), float(rng.uniform(0.15, 0.85)))
    glass = _noise(rng, (0.2, 0.4), (0.3, 0.5), float(rng.uniform(0.1, 0.3)))
    T = _pose(x, y, 0.0, yaw)
    parts = [
        box(T @ _pose(0.0, 0.0, 0.6), [length, 1.8, 0.8], body, sid),
        box(T @ _pose(-0.05 * length, 0.0, 1.25), [0.55 * length, 1.6, 0.5], glass, sid),
    ]
    return Scene.merge(*parts)


def urban_street(rng: np.random.Generator, length: float = 40.0, margin: float = 15.0) -> Scene:
    """A narrow city street along world +x with the vehicle's lane centred on y = 0.

    Right-hand traffic: the vehicle's lane (3.0–3.5 m), the oncoming lane to its left, and
    usually a parking lane with cars at the right kerb (sometimes at the left one too).
    Raised sidewalks (kerbs 10–15 cm) of 1.8–3 m, then building facades with shop windows
    on the ground floor, sign and lamp poles, bins and bollards at the kerbs; lane markings
    and the odd zebra crossing on the road. Every object within ~10 m of the lane, as in
    the urban drives push-broom calibration is done on: the structure at several heights
    (cars, kerbs, facades, poles) is what separates the LRF's pitch from its along-track
    offset, which a flat road alone cannot.

    surface_id: 0 road, 1 sidewalks and yards, 2 markings, then one id per object. Ground
    at z = 0; ``x in [-margin, length + margin]``.
    """
    if not (length > 0 and margin >= 0):
        raise InputFormatError("urban_street: length must be positive, margin >= 0")
    x0, x1 = -margin, length + margin
    lane = float(rng.uniform(3.0, 3.5))
    park_r = float(rng.uniform(2.0, 2.4)) if rng.random() < 0.8 else 0.0
    park_l = float(rng.uniform(2.0, 2.4)) if rng.random() < 0.4 else 0.0
    y_r = -(0.5 * lane + park_r)  # right kerb line
    y_l = 1.5 * lane + park_l  # left kerb line
    kerb = float(rng.uniform(0.10, 0.15))
    walk = {-1.0: float(rng.uniform(1.8, 3.0)), 1.0: float(rng.uniform(1.8, 3.0))}
    kerb_y = {-1.0: y_r, 1.0: y_l}
    parts: list[Scene] = []
    tile = 5.0
    n_tiles = max(1, math.ceil((x1 - x0) / tile))
    dx = (x1 - x0) / n_tiles
    stone = _noise(rng, (0.1, 0.3), (0.3, 0.5), 0.7)
    for i in range(n_tiles):
        xc = x0 + (i + 0.5) * dx
        road = _noise(rng, (0.3, 1.2), (0.5, 0.9), float(rng.uniform(0.25, 0.4)))
        parts.append(quad(_pose(xc, 0.5 * (y_r + y_l), 0.0), dx, y_l - y_r, road, surface_id=0))
        for side in (-1.0, 1.0):
            paving = _noise(rng, (0.2, 0.8), (0.6, 1.0), float(rng.uniform(0.5, 0.7)))
            yc = kerb_y[side] + side * 0.5 * walk[side]
            # The sidewalk slab: its top is the paving, its road-facing side the kerb stone.
            faces = (paving,) * 2 + ((stone, paving) if side < 0 else (paving, stone))
            parts.append(box(_pose(xc, yc, 0.5 * kerb), [dx, walk[side], kerb],
                             (*faces, paving, paving), surface_id=1))
            yard = _noise(rng, (0.5, 2.0), (0.6, 0.8), 0.45)
            yc = kerb_y[side] + side * (walk[side] + 10.0)
            parts.append(quad(_pose(xc, yc, 0.0), dx, 20.0, yard, surface_id=1))
    paint = ConstantTexture(0.95)
    x = x0 + float(rng.uniform(0.0, 6.0))
    while x + 3.0 < x1:  # dashed line between the lanes, 3 m on, 3 m off
        parts.append(quad(_pose(x + 1.5, 0.5 * lane, 0.005), 3.0, 0.12, paint, surface_id=2))
        x += 6.0
    if park_r > 0:  # solid edge line of the parking lane
        parts.append(quad(_pose(0.5 * (x0 + x1), -0.5 * lane, 0.005), x1 - x0, 0.1, paint,
                          surface_id=2))
    if rng.random() < 0.3:
        xz = float(rng.uniform(0.0, length))
        zebra = StripeTexture(period=1.0, angle=0.5 * np.pi, dark=0.3, light=0.95)
        parts.append(quad(_pose(xz, 0.5 * (y_r + y_l) + 0.0, 0.006), 3.0, y_l - y_r - 0.4,
                          zebra, surface_id=2))
    sid = 3
    for side in (-1.0, 1.0):
        y_f = kerb_y[side] + side * walk[side]  # foot of the facades
        x = x0
        while x < x1:
            w = min(float(rng.uniform(5.0, 14.0)), x1 - x)
            if w < 1.0:
                break
            depth = float(rng.uniform(8.0, 12.0))
            h = float(rng.uniform(7.0, 16.0))
            if rng.random() < 0.3:
                facade: Texture = CheckerTexture(float(rng.uniform(0.4, 1.2)),
                                                 dark=float(rng.uniform(0.1, 0.3)),
                                                 light=float(rng.uniform(0.6, 0.9)))
            else:
                facade = _noise(rng, (0.3, 2.0), (0.6, 1.0), 0.5)
            set_back = float(rng.uniform(0.0, 0.4))
            yc = y_f + side * (set_back + 0.5 * depth)
            parts.append(box(_pose(x + 0.5 * w, yc, 0.5 * h), [w, depth, h], facade, sid))
            # Shop windows and doors on the ground floor, just proud of the wall.
            xs = x + float(rng.uniform(0.3, 1.5))
            while xs + 1.2 < x + w - 0.3:
                ww = min(float(rng.uniform(1.2, 3.5)), x + w - 0.3 - xs)
                z_lo = float(rng.uniform(0.0, 0.8))
                z_hi = float(rng.uniform(2.0, 3.0))
                glass = _noise(rng, (0.2, 0.6), (0.3, 0.6), float(rng.uniform(0.1, 0.35)))
                y_w = y_f + side * (set_back - 0.01)
                parts.append(quad(_pose(xs + 0.5 * ww, y_w, 0.5 * (z_lo + z_hi))
                                  @ se3.make_transform(se3.so3_exp([-side * 0.5 * np.pi, 0, 0]),
                                                       np.zeros(3)),
                                  ww, z_hi - z_lo, glass, sid))
                xs += ww + float(rng.uniform(0.4, 2.0))
            sid += 1
            x += w + (float(rng.uniform(0.5, 2.0)) if rng.random() < 0.25 else 0.0)
    # Street furniture on the sidewalks, near the kerb: poles, bins, bollards.
    for side in (-1.0, 1.0):
        x = x0 + float(rng.uniform(0.0, 6.0))
        while x < x1 - 1.0:
            y = kerb_y[side] + side * float(rng.uniform(0.3, 0.7))
            kind = rng.random()
            if kind < 0.5:
                h = float(rng.uniform(3.0, 7.0))
                tex: Texture = StripeTexture(period=float(rng.uniform(0.3, 1.0)),
                                             angle=0.5 * np.pi, dark=0.15, light=0.85)
                parts.append(box(_pose(x, y, kerb + 0.5 * h), [0.14, 0.14, h], tex, sid))
            elif kind < 0.75:
                tex = _noise(rng, (0.1, 0.3), (0.3, 0.6), float(rng.uniform(0.2, 0.7)))
                parts.append(box(_pose(x, y, kerb + 0.5), [0.6, 0.6, 1.0], tex, sid))
            else:
                tex = ConstantTexture(float(rng.uniform(0.1, 0.9)))
                parts.append(box(_pose(x, y, kerb + 0.45), [0.2, 0.2, 0.9], tex, sid))
            sid += 1
            x += float(rng.uniform(4.0, 12.0))
    # Parked cars in the parking lanes, bumper to bumper with gaps.
    for side, width in ((-1.0, park_r), (1.0, park_l)):
        if width <= 0:
            continue
        x = x0 + float(rng.uniform(0.0, 3.0))
        while x < x1 - 5.0:
            car_len = float(rng.uniform(3.8, 4.8))
            if rng.random() < 0.75:
                y = kerb_y[side] - side * (0.25 + 0.9)
                parts.append(_parked_car(rng, x + 0.5 * car_len, y, car_len, sid))
                sid += 1
            x += car_len + float(rng.uniform(0.6, 3.0))
    return Scene.merge(*parts)


def mount_transforms(
    baseline: float = 0.24, cam_pitch_deg: float = 18.0, lrf_tilt_deg: float = 9.0
) -> dict[str, Array]:
    """The rig's true mounting: ``{"T_base_cam0", "T_base_cam1", "T_base_lrf"}`` (4, 4)."""
    # Optical frame (x right, y down, z forward) in base axes, then pitched down about base y.
    R_opt = np.column_stack([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
    R_cam = se3.so3_exp([0.0, math.radians(cam_pitch_deg), 0.0]) @ R_opt
    T_b_c0 = se3.make_transform(R_cam, [1.7, 0.5 * baseline, 1.55])
    T_b_c1 = se3.make_transform(R_cam, T_b_c0[:3, 3] + R_cam @ np.array([baseline, 0.0, 0.0]))
    s, c = math.sin(math.radians(lrf_tilt_deg)), math.cos(math.radians(lrf_tilt_deg))
    x_l = np.array([-s, 0.0, -c])  # centre of the field of view: down, tilted back
    y_l = np.array([0.0, 1.0, 0.0])
    T_b_l = se3.make_transform(np.column_stack([x_l, y_l, np.cross(x_l, y_l)]), [-0.4, 0.0, 1.5])
    return {"T_base_cam0": T_b_c0, "T_base_cam1": T_b_c1, "T_base_lrf": T_b_l}


def _vo_trajectory(truth: Trajectory, vo_noise: float, rng: np.random.Generator) -> Trajectory:
    """Odometry-like drift: every step's motion perturbed, errors accumulating."""
    rel = truth.relative_motions()
    poses = np.empty_like(truth.T_world_body)
    poses[0] = truth.T_world_body[0]
    for i, T_rel in enumerate(rel):
        step = float(np.linalg.norm(T_rel[:3, 3]))
        noisy = perturb_pose(T_rel, vo_noise * step, 0.1 * vo_noise * step, rng)
        poses[i + 1] = poses[i] @ noisy
    return Trajectory(truth.stamps, poses, truth.world, truth.body)


def simulate(
    seed: int,
    scenes: int = 1,
    length: float = 10.0,
    speed: float = 5.0,
    image_rate: float = 10.0,
    scan_rate: float = 50.0,
    width: int = 640,
    height: int = 480,
    pixel_noise: float = 0.01,
    vo_noise: float = 0.0,
    street: str = "urban",
    lead: float = 0.0,
) -> SimulatedDataset:
    """Drive ``scenes`` independent streets of ``length`` m each; see the module docstring.

    Images of both cameras are rendered at ``image_rate`` Hz (shared stamps), scans at
    ``scan_rate`` Hz, each beam from the LRF pose at its own firing time. The trajectory in
    the observations is the true one, or with ``vo_noise > 0`` a drifting estimate
    (per-step translation noise ``vo_noise`` x step length, rotation ``0.1 vo_noise`` rad per
    metre). ``street`` is ``"urban"`` (:func:`urban_street`: a narrow city street, parked
    cars, kerbs, facades within ~10 m) or ``"open"`` (:func:`~camlidar.sim.scene.street_scene`:
    a wide street with the buildings 6–8 m from the lane and little beside the road).
    ``lead`` metres more are driven after the scene with the LRF still scanning but no
    images: a scene cut out of a longer log, whose last images see ground the LRF sweeps
    after the scene ends (with ``lead = 0`` the last few metres of images have no swathe).
    """
    if int(scenes) < 1:
        raise InputFormatError(f"pushbroom-rig scenes: must be >= 1, got {scenes}")
    if not (length > 0 and speed > 0 and image_rate > 0 and scan_rate > 0):
        raise InputFormatError("pushbroom-rig: length, speed and rates must be positive")
    if not (pixel_noise >= 0 and vo_noise >= 0 and lead >= 0):
        raise InputFormatError("pushbroom-rig: noise levels and lead must be >= 0")
    if street not in STREETS:
        raise InputFormatError(f"pushbroom-rig street: one of {', '.join(STREETS)}, got {street!r}")
    check_image_size(width, height, "pushbroom-rig")
    rng = np.random.default_rng(seed)
    mounts = mount_transforms()
    f = 0.62 * width  # ~78 deg horizontal field of view at any resolution
    K = np.array([[f, 0.0, 0.5 * (width - 1)], [0.0, f, 0.5 * (height - 1)], [0.0, 0.0, 1.0]])
    cams = {n: PinholeCamera(K, np.zeros(5), width, height, n) for n in ("cam0", "cam1")}
    T_cam_base = {n: se3.inverse(mounts[f"T_base_{n}"]) for n in cams}
    rig = CameraRig(cams, T_cam_base, rig_frame="base")
    lrf = LrfModel.sick_lms151()
    drives = []
    for _ in range(int(scenes)):
        # The street reaches well past the end so the cameras always see buildings ahead.
        if street == "urban":
            scene = urban_street(rng, length=length + 30.0, margin=15.0)
        else:
            scene = street_scene(rng, length=length + 30.0, margin=15.0)
        truth_traj = vehicle_drive(rng, length + lead, speed=speed, rate_hz=_POSE_RATE_HZ,
                                   lateral_amplitude=_WANDER_M[street])
        t_end = float(truth_traj.stamps[-1])
        t_img = np.arange(0.0, min(length / speed, t_end) + 1e-9, 1.0 / image_rate)
        t_scan = np.arange(0.0, t_end - lrf.scan_period + 1e-9, 1.0 / scan_rate)
        images: list[list[Image]] = [[] for _ in cams]
        for t in t_img:
            T_w_b = truth_traj.interpolate(t)
            for c, name in enumerate(cams):
                img, _ = render(
                    scene, cams[name], T_w_b @ mounts[f"T_base_{name}"],
                    light_dir_world=_SUN, ambient=0.4, noise_sigma=pixel_noise, rng=rng,
                    background=0.8, stamp=float(t),
                )
                images[c].append(img)
        scans = pushbroom_scans(scene, lrf, truth_traj, mounts["T_base_lrf"], t_scan, rng)
        traj = _vo_trajectory(truth_traj, vo_noise, rng) if vo_noise > 0 else truth_traj
        drives.append(PushbroomDrive(traj, tuple(tuple(s) for s in images), tuple(scans)))
    obs = PushbroomObservations(rig, tuple(drives), lrf_frame=lrf.frame)
    truth = CalibrationResult(
        "truth",
        tuple(
            Extrinsic(T_cam_base[n] @ mounts["T_base_lrf"], n, lrf.frame) for n in cams
        ),
    )
    meta = {"lrf_model": "sick_lms151", "pose_rate_hz": _POSE_RATE_HZ, "street": street}
    return SimulatedDataset("pushbroom-rig", obs, truth, meta)


SCENARIO = register_scenario(
    Scenario(
        name="pushbroom-rig",
        summary="car with a forward stereo pair and a rear push-broom 2D LRF in a street",
        options=(
            Option("scenes", int, 1, "independent drives (streets)"),
            Option("length", float, 10.0, "metres driven per street"),
            Option("speed", float, 5.0, "vehicle speed, m/s"),
            Option("image_rate", float, 10.0, "camera frame rate, Hz"),
            Option("scan_rate", float, 50.0, "LRF scan rate, Hz"),
            Option("width", int, 640, "image width, pixels"),
            Option("height", int, 480, "image height, pixels"),
            Option("pixel_noise", float, 0.01, "image noise std, grey level in [0, 1]"),
            Option("vo_noise", float, 0.0, "odometry drift per metre (0 = true poses)"),
            Option("street", str, "urban", "urban (parked cars, kerbs, facades near) or open"),
            Option("lead", float, 0.0, "metres scanned after the scene without images"),
        ),
        simulate=simulate,
        quick={"length": 4.0, "lead": 6.0, "image_rate": 5.0, "scan_rate": 25.0, "width": 320,
               "height": 240},
    )
)
