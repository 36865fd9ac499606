"""Scenario ``spinning-lidar``: a car with a Velodyne-like lidar and one or two cameras.

The car drives along a textured street (KITTI-like: buildings, poles, parked cars) or
through a garage (near walls and boxes, where translation is well observed — seed 002
§3.1), stopping for ``n_scans`` scan–image pairs. The rig is mounted as on KITTI: the lidar
1.73 m above the ground, the cameras 0.27 m ahead of and 0.08 m below it looking forward,
camera 1 (if any) ``baseline`` metres to the right of camera 0. The true extrinsic gets a
small seeded rotation so it is not axis-aligned; the data's *nominal* extrinsic (the start of
a calibration without ``--init``) is the truth perturbed by ``init_error_cm`` /
``init_error_deg`` in random directions.

By default each stop's sweep is a snapshot from the stop's pose. With ``speed`` or
``yaw_rate`` the car moves through the sweep instead (planar, constant over one revolution):
each firing is cast from its own pose and reported in the lidar frame of its own time, as a
driver without motion compensation does. The sweep then starts and ends behind the car and
faces forward at the stop's pose, where the images are rendered (as KITTI triggers its
cameras); it runs anticlockwise seen from above (the HDL-64E's runs clockwise), so
:func:`~camlidar.data.sweep_motion.deskew_to_forward` undoes it with ``clockwise=False``.
With ``camera_delay`` (seconds) camera 1 of a rig is not triggered with camera 0: it takes
its image that much later, from where the moving car is then (cameras on separate clocks).

A moving car's frames carry the lidar's velocity (``ScanImageFrame.lidar_twist_at_image``).
With ``deskewed`` its sweeps are snapshots from the stops' poses, as after exact deskewing.
``speed_spread`` draws each stop's speed uniformly within ``speed +- speed_spread``, and
``yaw_rate_spread`` its turn rate within ``yaw_rate +- yaw_rate_spread``.
``image_delay`` (seconds) takes every image that long after the instant its sweep's points
refer to, from ``T_world_lidar @ se3_exp(image_delay * twist)``, while the images keep that
instant's stamp: a camera clock ``image_delay`` behind the lidar's, which method option
``estimate_clock_offset`` finds as ``+image_delay``. ``rolling_shutter`` (seconds, the
readout time) exposes row ``v`` of an ``H``-row image ``v * rolling_shutter / H`` after the
image's time, each row rendered from where the moving car is then, as a rolling-shutter
camera does (method option ``rolling_shutter_s``).

Monte-Carlo studies that need many noise draws of one drive use
:func:`spinning_lidar_scene` (ray cast once: the street, the stops and the truth of
``simulate_spinning_lidar(seed)``) and :func:`draw_spinning_lidar` (the sensor noise, the
nominal's perturbation and optionally a subset of the stops, drawn afresh from a seed).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from camlidar.data.extrinsic import Extrinsic
from camlidar.data.result import CalibrationResult
from camlidar.data.scan_image import ScanImageFrame, ScanImageObservations
from camlidar.data.sensors import Image, PointCloud
from camlidar.data.trajectory import Trajectory
from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.geometry.camera import PinholeCamera
from camlidar.sim.camera_sim import check_image_size, render, shaded_intensity
from camlidar.sim.lidar_sim import HEADS, SpinningLidarModel
from camlidar.sim.noise import add_pixel_noise, add_range_noise, quantize_uint8
from camlidar.sim.raycast import raycast
from camlidar.sim.registry import Option, Scenario, SimulatedDataset, register_scenario
from camlidar.sim.scene import Scene, room_scene, street_scene

__all__ = [
    "SpinningLidarScene",
    "draw_spinning_lidar",
    "kitti_mount",
    "simulate_spinning_lidar",
    "spinning_lidar_scene",
]

F64 = NDArray[np.float64]

# Share of a surface's shade that does not depend on the light direction.
_AMBIENT = 0.6

# Camera optical axes in the lidar frame: z_cam = x_lidar, x_cam = -y_lidar, y_cam = -z_lidar.
_R_LIDAR_CAM = np.column_stack([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


def _random_direction(rng: np.random.Generator) -> F64:
    v = rng.normal(size=3)
    return np.asarray(v / np.linalg.norm(v))


def kitti_mount(rng: np.random.Generator) -> F64:
    """True ``T_lidar_cam0`` (4, 4): the KITTI-like mount plus a small seeded rotation (~1 deg).

    Draws three normals from ``rng``; the scenarios that share this car rig call it first.
    """
    T_lidar_cam0 = se3.make_transform(_R_LIDAR_CAM, [0.27, 0.0, -0.08])
    return np.asarray(T_lidar_cam0 @ se3.se3_exp(np.r_[0, 0, 0, rng.normal(0, 0.015, 3)]))


@dataclass(frozen=True)
class _Rig:
    """The sensors, the true mount and the world of one simulated drive."""

    model: SpinningLidarModel
    cams: list[PinholeCamera]
    T_lidar_cam0: F64
    T_cam0_lidar: F64
    T_cam_rig: list[F64]
    world: Scene
    z_lidar: float

    def T_world_cam(self, T_world_lidar: F64, c: int) -> F64:
        """(4, 4) pose of camera ``c`` when the lidar is at ``T_world_lidar``."""
        return np.asarray(T_world_lidar @ self.T_lidar_cam0 @ se3.inverse(self.T_cam_rig[c]))


def _check_options(scene: str, n_scans: int, cameras: int) -> None:
    if scene not in ("street", "garage"):
        raise InputFormatError(f"scene: 'street' or 'garage', got {scene!r}")
    if not 1 <= n_scans <= 200:
        raise InputFormatError(f"n_scans: expected 1..200, got {n_scans}")
    if cameras not in (1, 2):
        raise InputFormatError(f"cameras: 1 or 2, got {cameras}")


def _rig(
    rng: np.random.Generator, scene: str, n_scans: int, cameras: int, lidar: str, width: int,
    height: int, hfov_deg: float, baseline: float, reflectivity_noise: float, response: str,
) -> _Rig:
    model = SpinningLidarModel.named(lidar, reflectivity_sigma=float(reflectivity_noise),
                                     reflectivity_response=response)
    cams = [
        PinholeCamera.from_fov(width, height, hfov_deg, frame=f"cam{i}") for i in range(cameras)
    ]
    T_lidar_cam0 = kitti_mount(rng)
    T_cam0_lidar = se3.inverse(T_lidar_cam0)
    T_cam_rig = [np.eye(4)]
    if cameras == 2:
        T_cam1_cam0 = np.eye(4)
        T_cam1_cam0[0, 3] = -baseline  # camera 1 sits +baseline along cam0's x (right)
        T_cam_rig.append(T_cam1_cam0)
    if scene == "street":
        world = street_scene(rng, length=max(30.0, 4.0 * n_scans + 20.0))
        z_lidar = 1.73
    else:
        world = room_scene(rng, size=(24.0, 10.0, 3.2), n_boxes=14, checker_posters=0)
        z_lidar = 1.4
    return _Rig(model, cams, T_lidar_cam0, T_cam0_lidar, T_cam_rig, world, z_lidar)


def _stop_pose(rng: np.random.Generator, scene: str, k: int, n_scans: int, z_lidar: float) -> F64:
    """T_world_lidar (4, 4) of stop ``k``."""
    if scene == "street":
        x = 5.0 + 4.0 * k + float(rng.uniform(-0.5, 0.5))
        y = float(rng.uniform(-1.5, 1.5))
        x_max = 4.0 * n_scans + 20.0
        yaw = float(rng.normal(0.0, 0.15))
        x = min(x, x_max)
    else:
        x = float(rng.uniform(-8.0, 8.0))
        y = float(rng.uniform(-2.5, 2.5))
        yaw = float(rng.uniform(-np.pi, np.pi))
    return se3.transform_from_xyz_rpy([x, y, z_lidar, 0.0, 0.0, yaw])


def _nominal(rng: np.random.Generator, T_cam0_lidar: F64, init_error_cm: float,
             init_error_deg: float) -> F64:
    xi = np.r_[
        _random_direction(rng) * init_error_cm / 100.0,
        _random_direction(rng) * np.radians(init_error_deg),
    ]
    return se3.se3_exp(xi) @ T_cam0_lidar


def _meta(seed: int, scene: str, n_scans: int, cameras: int, lidar: str) -> dict[str, Any]:
    """Scenario options as ``dataset.yaml`` records them."""
    return {
        "scenario": "spinning-lidar",
        "seed": int(seed),
        "scene": scene,
        "n_scans": int(n_scans),
        "cameras": int(cameras),
        "lidar": lidar,
    }


def _dataset(
    rig: _Rig, frames: list[ScanImageFrame], nominal: F64, meta: dict[str, Any],
    clock_offset_s: float | None = None,
    rolling_shutter_s: float = 0.0,
) -> SimulatedDataset:
    cams, T_cam_rig = rig.cams, rig.T_cam_rig
    obs = ScanImageObservations(
        tuple(cams),
        tuple(T_cam_rig),
        tuple(frames),
        rig.model.frame,
        nominal,
        "simulated nominal (truth perturbed)",
    )
    truth = CalibrationResult(
        "truth",
        tuple(
            Extrinsic(T_cam_rig[c] @ rig.T_cam0_lidar, cams[c].frame, rig.model.frame)
            for c in range(len(cams))
        ),
        # a moving car's camera clock: its offset from the lidar's (image_delay), what
        # estimate_clock_offset finds and ``camlidar evaluate`` compares
        # (and its rolling shutter, which overlays of the truth apply)
        ({} if clock_offset_s is None else {"clock_offset_ms": 1000.0 * clock_offset_s})
        | ({"rolling_shutter_s": rolling_shutter_s} if rolling_shutter_s > 0.0 else {}),
        {},
    )
    return SimulatedDataset("scan-image", obs, truth, meta)


def simulate_spinning_lidar(
    seed: int,
    scene: str = "street",
    n_scans: int = 10,
    cameras: int = 1,
    lidar: str = "hdl64e",
    width: int = 621,
    height: int = 188,
    hfov_deg: float = 81.0,
    baseline: float = 0.54,
    reflectivity_noise: float = 0.03,
    image_noise: float = 0.01,
    response: str = "linear",
    init_error_cm: float = 5.0,
    init_error_deg: float = 2.0,
    supersample: int = 2,
    speed: float = 0.0,
    yaw_rate: float = 0.0,
    camera_delay: float = 0.0,
    speed_spread: float = 0.0,
    image_delay: float = 0.0,
    deskewed: bool = False,
    yaw_rate_spread: float = 0.0,
    rolling_shutter: float = 0.0,
) -> SimulatedDataset:
    """Simulate ``n_scans`` scan–image pairs; see the module docstring (``speed`` m/s along
    the lidar's x and ``yaw_rate`` rad/s, left positive: the car's motion through each
    sweep; ``camera_delay`` s: camera 1's image after camera 0's; ``speed_spread`` m/s,
    ``yaw_rate_spread`` rad/s, ``image_delay`` s, ``deskewed``: the stops' speeds and turn
    rates, the camera clock, snapshot sweeps; ``rolling_shutter`` s: the readout time of a
    rolling shutter, row ``v`` of an ``H``-row image exposed ``v * rolling_shutter / H``
    after the image's time)."""
    _check_options(scene, n_scans, cameras)
    check_image_size(width, height, "spinning-lidar")
    motion = (speed, yaw_rate, camera_delay, speed_spread, image_delay, yaw_rate_spread,
              rolling_shutter)
    if not all(np.isfinite(v) for v in motion):
        raise InputFormatError("speed, yaw_rate, camera_delay, speed_spread, image_delay, "
                               "yaw_rate_spread, rolling_shutter: expected finite, got "
                               f"{', '.join(str(v) for v in motion)}")
    if camera_delay != 0.0 and cameras < 2:
        raise InputFormatError("camera_delay: delays camera 1 of a rig; needs cameras=2")
    moving = speed != 0.0 or yaw_rate != 0.0 or speed_spread != 0.0 or yaw_rate_spread != 0.0
    if not moving and (image_delay != 0.0 or deskewed or rolling_shutter != 0.0):
        raise InputFormatError("image_delay, deskewed and rolling_shutter need a moving car "
                               "(speed, yaw_rate or their spreads)")
    if not 0.0 <= rolling_shutter <= 0.2:
        raise InputFormatError(f"rolling_shutter: expected a readout time in 0..0.2 s, got "
                               f"{rolling_shutter}")
    if speed_spread < 0.0 or yaw_rate_spread < 0.0:
        raise InputFormatError(f"speed_spread, yaw_rate_spread: expected >= 0, got "
                               f"{speed_spread}, {yaw_rate_spread}")
    rng = np.random.default_rng(seed)
    rig = _rig(rng, scene, n_scans, cameras, lidar, width, height, hfov_deg, baseline,
               reflectivity_noise, response)
    frames = []
    for k in range(n_scans):
        T_world_lidar = _stop_pose(rng, scene, k, n_scans, rig.z_lidar)
        stamp = 0.1 * k
        # this stop's speed; drawn only with a spread, so other streams stay as they were
        v = float(speed) + (float(rng.uniform(-speed_spread, speed_spread))
                            if speed_spread > 0.0 else 0.0)
        w = float(yaw_rate) + (float(rng.uniform(-yaw_rate_spread, yaw_rate_spread))
                               if yaw_rate_spread > 0.0 else 0.0)
        twist = np.array([v, 0.0, 0.0, 0.0, 0.0, w])
        if moving and not deskewed:
            cloud = _moving_sweep(rig, T_world_lidar, v, w, rng, stamp)
            stamp += 0.5 * rig.model.revolution_s  # the images: when the lidar faces forward
        else:
            cloud = rig.model.scan(rig.world, T_world_lidar, rng, stamp=stamp)
        light = np.r_[rng.normal(0, 0.5, 2), 1.0]
        # the lidar's velocity at each camera's image: camera 1's camera_delay of planar
        # motion (straight along the x of then, turned) turns it by yaw_rate * delay
        turns = [w * (float(camera_delay) if c > 0 else 0.0) for c in range(len(rig.cams))]
        twists = tuple(np.array([v * np.cos(a), -v * np.sin(a), 0.0, 0.0, 0.0, w])
                       for a in turns)
        images = []
        for c, cam in enumerate(rig.cams):
            delay = float(camera_delay) if c > 0 else 0.0
            # where the car is when this camera fires: image_delay along the twist, then
            # camera 1's delay (planar motion, as through the sweep)
            T_world_lidar_c = T_world_lidar if image_delay == 0.0 else (
                T_world_lidar @ se3.se3_exp(float(image_delay) * twist))
            if delay != 0.0:
                T_world_lidar_c = T_world_lidar_c @ _planar_motion(v, w, delay)
            T_world_cam = rig.T_world_cam(T_world_lidar_c, c)
            if rolling_shutter != 0.0:
                # each row from where the car is when that row is exposed, at the
                # velocity the frame reports for this camera (constant over the readout)
                rows = np.arange(cam.height) * (float(rolling_shutter) / cam.height)
                T_world_cam = np.stack([rig.T_world_cam(T_world_lidar_c
                                                        @ se3.se3_exp(dt * twists[c]), c)
                                        for dt in rows])
            img, _ = render(
                rig.world,
                cam,
                T_world_cam,
                noise_sigma=float(image_noise),
                rng=rng,
                supersample=int(supersample),
                light_dir_world=light,
                ambient=_AMBIENT,
                stamp=stamp + delay,
            )
            images.append(img)
        frames.append(ScanImageFrame(cloud, tuple(images), f"{k:04d}",
                                     lidar_twist_at_image=twists if moving else None))
    nominal = _nominal(rng, rig.T_cam0_lidar, init_error_cm, init_error_deg)
    meta = _meta(seed, scene, n_scans, cameras, lidar)
    if moving:
        meta.update(speed=float(speed), yaw_rate=float(yaw_rate))
    if camera_delay != 0.0:
        meta.update(camera_delay=float(camera_delay))
    for key, value in (("speed_spread", speed_spread), ("yaw_rate_spread", yaw_rate_spread),
                       ("image_delay", image_delay), ("rolling_shutter", rolling_shutter)):
        if value != 0.0:
            meta[key] = float(value)
    if deskewed:
        meta.update(deskewed=True)
    return _dataset(rig, frames, nominal, meta, float(image_delay) if moving else None,
                    float(rolling_shutter))


def _planar_motion(speed: float, yaw_rate: float, dt: float) -> F64:
    """(4, 4) the car's (lidar's) pose ``dt`` seconds on, in its pose now: ``speed * dt``
    along its x, turned ``yaw_rate * dt`` about its z."""
    return se3.transform_from_xyz_rpy([speed * dt, 0.0, 0.0, 0.0, 0.0, yaw_rate * dt])


def _moving_sweep(rig: _Rig, T_world_lidar: F64, speed: float, yaw_rate: float,
                  rng: np.random.Generator, stamp: float) -> PointCloud:
    """One revolution while the car moves (module docstring): the lidar faces forward at
    ``T_world_lidar`` half a revolution after ``stamp``; points in the lidar frame of their
    firing time."""
    rev = rig.model.revolution_s
    t_forward = stamp + 0.5 * rev
    t = np.linspace(stamp - 0.01, stamp + rev + 0.01, 61)  # covers the sweep; planar motion
    poses = np.array([T_world_lidar @ _planar_motion(speed, yaw_rate, d) for d in t - t_forward])
    # The sensor mounted turned half round: its sweep, which starts at its own azimuth 0,
    # starts behind the car; its points are turned back into the lidar frame.
    R_half = se3.transform_from_xyz_rpy([0.0, 0.0, 0.0, 0.0, 0.0, np.pi])
    c = rig.model.scan_moving(rig.world, Trajectory(t, poses), R_half, rng, stamp=stamp)
    return PointCloud(c.xyz @ R_half[:3, :3].T, c.intensity, c.ring, c.time, c.stamp, c.frame)


@dataclass(frozen=True, eq=False)
class SpinningLidarScene:
    """The noise-free, ray-cast part of one simulated drive, for many noise draws.

    Built by :func:`spinning_lidar_scene`; :func:`draw_spinning_lidar` adds the sensor noise.
    Per stop ``k`` (lists of length ``n_scans``):

    Attributes:
        rig: the lidar model, cameras, true mount (``T_lidar_cam0``) and world.
        beams: (M_k,) indices into ``rig.model.beam_grid()`` of the beams that hit a surface
            within the lidar's maximum range.
        ranges: (M_k,) true range of those beams, metres.
        reflectivity: (M_k,) physical reflectivity ``albedo * cos(incidence)`` in [0, 1].
        intensity: per camera, (H, W) float64 grey level in [0, 1] before pixel noise and
            quantisation (``render``'s shading, supersampled).
        reflectivity_noise, image_noise, init_error_cm, init_error_deg: the defaults of a draw.
        meta: scenario options (as ``simulate_spinning_lidar`` writes them).
    """

    rig: _Rig
    beams: list[NDArray[np.int64]]
    ranges: list[F64]
    reflectivity: list[F64]
    intensity: list[list[F64]]
    reflectivity_noise: float
    image_noise: float
    init_error_cm: float
    init_error_deg: float
    meta: dict[str, Any]

    @property
    def n_scans(self) -> int:
        """Number of stops."""
        return len(self.beams)

    @property
    def T_cam0_lidar(self) -> F64:
        """(4, 4) true extrinsic of camera 0."""
        return self.rig.T_cam0_lidar


def spinning_lidar_scene(
    seed: int,
    scene: str = "street",
    n_scans: int = 10,
    cameras: int = 1,
    lidar: str = "hdl64e",
    width: int = 621,
    height: int = 188,
    hfov_deg: float = 81.0,
    baseline: float = 0.54,
    reflectivity_noise: float = 0.03,
    image_noise: float = 0.01,
    response: str = "linear",
    init_error_cm: float = 5.0,
    init_error_deg: float = 2.0,
    supersample: int = 2,
) -> SpinningLidarScene:
    """Ray-cast the drive of ``simulate_spinning_lidar(seed, ...)`` once, without noise.

    Same arguments and the same random stream: the world, the stops, the lights and the
    truth are those of ``simulate_spinning_lidar`` with these arguments (its noise draws are
    made and discarded so that later draws of the stream stay the same). The noise and the
    nominal then come from :func:`draw_spinning_lidar`.
    """
    _check_options(scene, n_scans, cameras)
    rng = np.random.default_rng(seed)
    rig = _rig(rng, scene, n_scans, cameras, lidar, width, height, hfov_deg, baseline,
               reflectivity_noise, response)
    model = rig.model
    d_l, _, _ = model.beam_grid()
    beams, ranges, refls, intensity = [], [], [], []
    for k in range(n_scans):
        T_world_lidar = _stop_pose(rng, scene, k, n_scans, rig.z_lidar)
        d_world = se3.transform_points(
            se3.make_transform(T_world_lidar[:3, :3], np.zeros(3)), d_l
        )
        hits = raycast(rig.world, T_world_lidar[:3, 3], d_world, max_range=model.max_range)
        # model.scan's draws: range noise on every beam, reflectivity noise on every beam.
        if model.range_sigma > 0:
            rng.normal(0.0, model.range_sigma, size=d_l.shape[0])
        if model.reflectivity_sigma > 0:
            rng.normal(0.0, model.reflectivity_sigma, size=d_l.shape[0])
        idx = np.flatnonzero(hits.hit)
        beams.append(idx.astype(np.int64))
        ranges.append(hits.range[idx].copy())
        refls.append(hits.albedo[idx] * np.abs(hits.cos_incidence(d_world)[idx]))
        light = np.r_[rng.normal(0, 0.5, 2), 1.0]
        per_cam = []
        for c, cam in enumerate(rig.cams):
            T_world_cam = rig.T_world_cam(T_world_lidar, c)
            per_cam.append(shaded_intensity(rig.world, cam, T_world_cam, light_dir_world=light,
                                            ambient=_AMBIENT, supersample=int(supersample)))
            if image_noise > 0:  # render's pixel-noise draw
                rng.normal(0.0, float(image_noise), size=(cam.height, cam.width))
        intensity.append(per_cam)
    meta = _meta(seed, scene, n_scans, cameras, lidar)
    return SpinningLidarScene(rig, beams, ranges, refls, intensity, float(reflectivity_noise),
                              float(image_noise), float(init_error_cm), float(init_error_deg),
                              meta)


def draw_spinning_lidar(
    scene: SpinningLidarScene, seed: int, frames: Sequence[int] | None = None
) -> SimulatedDataset:
    """One noise draw of a ray-cast drive: the same sensor model as ``simulate_spinning_lidar``.

    From ``numpy.random.default_rng(seed)``: Gaussian range noise along each beam (the lidar
    model's ``range_sigma``; returns then outside [min_range, max_range] are dropped),
    reflectivity noise (after the response, clipped to [0, 1]), pixel noise (clipped, then
    rounded to uint8) and the nominal's perturbation (``init_error_cm`` / ``init_error_deg``
    in random directions). ``frames`` picks stops (indices into the scene's, in the given
    order; all by default); each keeps its own stamp ``0.1 * k`` and name.
    """
    idx = list(range(scene.n_scans)) if frames is None else [int(k) for k in frames]
    if not idx or any(not 0 <= k < scene.n_scans for k in idx):
        raise InputFormatError(
            f"frames: expected indices in 0..{scene.n_scans - 1}, got {list(frames or [])}"
        )
    rng = np.random.default_rng(seed)
    rig, model = scene.rig, scene.rig.model
    d_l, ring, az = model.beam_grid()
    out = []
    for k in idx:
        b = scene.beams[k]
        r = add_range_noise(scene.ranges[k], model.range_sigma, rng)
        r = np.where((r >= model.min_range) & (r <= model.max_range), r, np.nan)
        # The beams that hit, through the model's own cloud assembly (response, noise, times).
        cloud = model.returns_cloud(d_l[b], r, scene.reflectivity[k], ring[b], az[b], 0.1 * k,
                                    rng, reflectivity_sigma=scene.reflectivity_noise)
        images = tuple(
            Image(quantize_uint8(add_pixel_noise(img, scene.image_noise, rng)),
                  stamp=0.1 * k, frame=cam.frame)
            for img, cam in zip(scene.intensity[k], rig.cams, strict=True)
        )
        out.append(ScanImageFrame(cloud, images, f"{k:04d}"))
    nominal = _nominal(rng, rig.T_cam0_lidar, scene.init_error_cm, scene.init_error_deg)
    meta = {**scene.meta, "n_scans": len(idx), "noise_seed": int(seed), "stops": idx}
    return _dataset(rig, out, nominal, meta)


register_scenario(
    Scenario(
        name="spinning-lidar",
        summary="car with a 3D spinning lidar and 1-2 cameras in a street or garage, "
        "scan-image pairs (targetless mi/chi2/nid/edge)",
        options=(
            Option("scene", str, "street", "street (KITTI-like) or garage (near walls)"),
            Option("n_scans", int, 10, "number of scan-image pairs"),
            Option("cameras", int, 1, "1 or 2 (stereo rig with known baseline)"),
            Option("lidar", str, "hdl64e", "the head: " + ", ".join(HEADS)),
            Option("width", int, 621, "image width in pixels"),
            Option("height", int, 188, "image height in pixels"),
            Option("init_error_cm", float, 5.0, "nominal extrinsic translation error"),
            Option("init_error_deg", float, 2.0, "nominal extrinsic rotation error"),
            Option("response", str, "linear", "lidar reflectivity response: linear, nonmonotone"),
            Option("speed", float, 0.0, "car speed through each sweep, m/s (0: snapshots)"),
            Option("yaw_rate", float, 0.0, "car turn rate through each sweep, rad/s, left +"),
            Option("camera_delay", float, 0.0, "camera 1's image this many seconds after "
                   "camera 0's, from the moving car (cameras=2)"),
            Option("speed_spread", float, 0.0, "each stop's speed uniform in speed +- this, "
                   "m/s (a clock offset is observed where speeds differ)"),
            Option("yaw_rate_spread", float, 0.0, "each stop's turn rate uniform in "
                   "yaw_rate +- this, rad/s"),
            Option("image_delay", float, 0.0, "every image this many seconds after its "
                   "sweep's instant, stamped at that instant (a camera clock behind)"),
            Option("deskewed", bool, False, "a moving car's sweeps as snapshots (exactly "
                   "deskewed)"),
            Option("rolling_shutter", float, 0.0, "rolling-shutter readout time, s: row v of "
                   "H exposed v * this / H after the image's time (a moving car)"),
        ),
        simulate=simulate_spinning_lidar,
        quick={"n_scans": 6, "scene": "garage", "width": 414, "height": 125},
    )
)
