"""Simulated laser range sensors: a 2D rangefinder (LRF) and a 3D spinning lidar.

Both cast one ray per beam from the sensor origin (no per-laser offsets), add Gaussian range
noise along the beam, and derive the return intensity from the albedo of the hit surface
times the cosine of the incidence angle (a Lambertian target seen by a co-located emitter
and receiver).

Frames: an LRF scans its own z = 0 plane (x forward, y left), beam angles counter-clockwise
from +x, centred on 0. A spinning lidar's beam at elevation ``e`` and azimuth ``a`` points
along ``(cos e cos a, cos e sin a, sin e)`` of its frame (x forward, y left, z up).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from camlidar.data.sensors import LaserScan, PointCloud
from camlidar.data.trajectory import Trajectory
from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.sim.noise import add_range_noise
from camlidar.sim.raycast import raycast
from camlidar.sim.scene import Scene

__all__ = [
    "HEADS",
    "RESPONSES",
    "LrfModel",
    "SpinningLidarModel",
    "linear_response",
    "nonmonotone_response",
    "pushbroom_scans",
]

Array = NDArray[np.float64]

# The spinning heads SpinningLidarModel.named knows (the simulators' ``lidar`` option).
HEADS = ("hdl64e", "hdl32e", "vlp16")


def linear_response(x: Array) -> Array:
    """Reported reflectivity equals the physical one (monotone)."""
    return np.asarray(x, dtype=np.float64)


def nonmonotone_response(x: Array) -> Array:
    """A bump: rises to 1 at 0.6 then falls to ~0.73 at 1 (``(x/0.6)^2 exp(2 (1 - x/0.6))``).

    Models a receiver whose gain curve is not monotone, so dark and bright surfaces can report
    the same intensity: a case where correlation-based costs fail and mutual information does
    not.
    """
    z = np.asarray(x, dtype=np.float64) / 0.6
    return np.asarray(z * z * np.exp(2.0 * (1.0 - z)), dtype=np.float64)


RESPONSES: dict[str, Callable[[Array], Array]] = {
    "linear": linear_response,
    "nonmonotone": nonmonotone_response,
}


def _check_pos(v: float, name: str) -> float:
    x = float(v)
    if not (x > 0 and math.isfinite(x)):
        raise InputFormatError(f"{name}: must be a positive finite number, got {v}")
    return x


def _check_nonneg(v: float, name: str) -> float:
    x = float(v)
    if not (x >= 0 and math.isfinite(x)):
        raise InputFormatError(f"{name}: must be a finite number >= 0, got {v}")
    return x


def _beam_returns(
    scene: Scene, origins: Array, d_world: Array, max_range: float, min_range: float,
    range_sigma: float, rng: np.random.Generator,
) -> tuple[Array, Array, NDArray[np.int64]]:
    """Noisy ranges (NaN where no valid return), cos-weighted albedo and surface ids."""
    hits = raycast(scene, origins, d_world, max_range=max_range)
    r = add_range_noise(hits.range, range_sigma, rng)
    with np.errstate(invalid="ignore"):
        ok = hits.hit & (r >= min_range) & (r <= max_range)
    r = np.where(ok, r, np.nan)
    cos = np.abs(hits.cos_incidence(d_world))
    refl = np.where(ok, hits.albedo * cos, 0.0)
    return r, refl, hits.surface_id


@dataclass(frozen=True, eq=False)
class LrfModel:
    """A 2D laser rangefinder (rotating mirror), scanning its own z = 0 plane.

    Attributes:
        fov_deg: angular field of view, centred on +x.
        step_deg: angular resolution; there are ``round(fov / step) + 1`` beams.
        range_sigma: std of the Gaussian range noise, metres.
        max_range, min_range: returns outside ``[min_range, max_range]`` are NaN.
        frame: sensor frame name.
        scan_period: seconds per mirror revolution; beam ``i`` fires at
            ``stamp + (angles[i] - angles[0]) / (2 pi) * scan_period``.
        intensity_sigma: std of Gaussian noise on the intensity (albedo * cos incidence).
    """

    fov_deg: float = 270.0
    step_deg: float = 0.25
    range_sigma: float = 0.01
    max_range: float = 30.0
    min_range: float = 0.1
    frame: str = "lrf"
    scan_period: float = 0.025
    intensity_sigma: float = 0.0
    angles: Array = field(init=False, repr=False)

    def __post_init__(self) -> None:
        fov = _check_pos(self.fov_deg, "LrfModel fov_deg")
        step = _check_pos(self.step_deg, "LrfModel step_deg")
        if fov > 360.0 or step > fov:
            raise InputFormatError("LrfModel: need 0 < step_deg <= fov_deg <= 360")
        _check_nonneg(self.range_sigma, "LrfModel range_sigma")
        _check_nonneg(self.intensity_sigma, "LrfModel intensity_sigma")
        _check_pos(self.scan_period, "LrfModel scan_period")
        if not 0 <= self.min_range < self.max_range:
            raise InputFormatError("LrfModel: need 0 <= min_range < max_range")
        n = round(fov / step) + 1
        angles = np.radians((np.arange(n) - 0.5 * (n - 1)) * step)
        angles.setflags(write=False)
        object.__setattr__(self, "angles", angles)

    @classmethod
    def hokuyo_utm30lx(cls, frame: str = "lrf") -> LrfModel:
        """Hokuyo UTM-30LX: 270 deg at 0.25 deg (1081 beams), 40 Hz, 30 m, ~1 cm noise."""
        return cls(270.0, 0.25, 0.01, 30.0, 0.1, frame, 0.025)

    @classmethod
    def sick_lms151(cls, frame: str = "lrf") -> LrfModel:
        """SICK LMS151: 270 deg at 0.5 deg (541 beams), 50 Hz, 50 m, ~1.2 cm noise."""
        return cls(270.0, 0.5, 0.012, 50.0, 0.5, frame, 0.02)

    @property
    def directions(self) -> Array:
        """(N, 3) unit beam directions in the sensor frame (z = 0)."""
        a = self.angles
        return np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)

    @property
    def beam_offsets(self) -> Array:
        """(N,) firing time of each beam after the scan stamp, seconds."""
        return (self.angles - self.angles[0]) / (2.0 * np.pi) * self.scan_period

    def scan(
        self, scene: Scene, T_world_lrf: ArrayLike, rng: np.random.Generator,
        stamp: float = 0.0,
    ) -> LaserScan:
        """One scan from a fixed pose ``T_world_lrf`` (4, 4); misses are NaN ranges."""
        T = se3.validate_transform(T_world_lrf, "T_world_lrf")
        d_world = se3.transform_points(se3.make_transform(T[:3, :3], np.zeros(3)),
                                       self.directions)
        r, refl, _ = _beam_returns(scene, T[:3, 3], d_world, self.max_range, self.min_range,
                                   self.range_sigma, rng)
        return LaserScan(self.angles, r, self._intensity(refl, rng), float(stamp), self.frame,
                         float(stamp) + self.beam_offsets)

    def _intensity(self, refl: Array, rng: np.random.Generator) -> Array:
        if self.intensity_sigma > 0:
            refl = refl + rng.normal(0.0, self.intensity_sigma, refl.shape)
        return np.clip(refl, 0.0, 1.0)


@dataclass(frozen=True, eq=False)
class SpinningLidarModel:
    """A multi-beam spinning lidar (Velodyne-like).

    Attributes:
        elevations_deg: (R,) elevation of each laser; ring index ``r`` is its position here.
        n_azimuth: firings per revolution; azimuth ``j`` is ``2 pi j / n_azimuth``
            counter-clockwise from +x.
        range_sigma: std of the Gaussian range noise, metres.
        max_range: farther returns are dropped; ``min_range``: nearer ones too.
        reflectivity_response: maps physical reflectivity ``albedo * cos(incidence)`` in
            [0, 1] to the reported intensity: ``"linear"``, ``"nonmonotone"`` (see
            :func:`nonmonotone_response`) or a callable on (N,) arrays.
        reflectivity_sigma: std of Gaussian noise on the reported intensity (clipped to [0, 1]).
        frame: sensor frame name.
        revolution_s: seconds per revolution (0.1 s = 10 Hz).
    """

    elevations_deg: Array
    n_azimuth: int
    range_sigma: float = 0.02
    max_range: float = 120.0
    reflectivity_response: str | Callable[[Array], Array] = "linear"
    reflectivity_sigma: float = 0.0
    frame: str = "lidar"
    min_range: float = 0.5
    revolution_s: float = 0.1

    def __post_init__(self) -> None:
        e = np.array(self.elevations_deg, dtype=np.float64).reshape(-1)
        if e.size == 0 or not np.all(np.abs(e) < 90.0):
            raise InputFormatError("SpinningLidarModel elevations_deg: need values in (-90, 90)")
        e.setflags(write=False)
        object.__setattr__(self, "elevations_deg", e)
        if int(self.n_azimuth) < 1:
            raise InputFormatError("SpinningLidarModel n_azimuth: must be >= 1")
        object.__setattr__(self, "n_azimuth", int(self.n_azimuth))
        _check_nonneg(self.range_sigma, "SpinningLidarModel range_sigma")
        _check_nonneg(self.reflectivity_sigma, "SpinningLidarModel reflectivity_sigma")
        _check_pos(self.revolution_s, "SpinningLidarModel revolution_s")
        if not 0 <= self.min_range < self.max_range:
            raise InputFormatError("SpinningLidarModel: need 0 <= min_range < max_range")
        resp = self.reflectivity_response
        if isinstance(resp, str) and resp not in RESPONSES:
            raise InputFormatError(
                f"reflectivity_response: expected one of {sorted(RESPONSES)} or a callable, "
                f"got {resp!r}"
            )
        if not isinstance(resp, str) and not callable(resp):
            raise InputFormatError("reflectivity_response: not a name or a callable")

    @classmethod
    def hdl64e(cls, **overrides: object) -> SpinningLidarModel:
        """Velodyne HDL-64E: 64 rings from -24.8 to +2 deg, 2000 azimuths, 10 Hz, 120 m.

        The upper block spans +2 .. -8.33 deg (1/3 deg spacing), the lower -8.83 .. -24.8 deg;
        rings are ordered by elevation, lowest first.
        """
        upper = np.linspace(-8.33, 2.0, 32)
        lower = np.linspace(-24.8, -8.83, 32)
        args: dict[str, object] = {"elevations_deg": np.concatenate([lower, upper]),
                                   "n_azimuth": 2000, "range_sigma": 0.02, "max_range": 120.0}
        args.update(overrides)
        return cls(**args)  # type: ignore[arg-type]

    @classmethod
    def vlp16(cls, **overrides: object) -> SpinningLidarModel:
        """Velodyne VLP-16: 16 rings -15 .. +15 deg every 2 deg, 1800 azimuths, 10 Hz, 100 m."""
        args: dict[str, object] = {"elevations_deg": np.arange(-15.0, 15.1, 2.0),
                                   "n_azimuth": 1800, "range_sigma": 0.03, "max_range": 100.0}
        args.update(overrides)
        return cls(**args)  # type: ignore[arg-type]

    @classmethod
    def hdl32e(cls, **overrides: object) -> SpinningLidarModel:
        """Velodyne HDL-32E: 32 rings -30.67 .. +10.67 deg every 4/3 deg, 2170 azimuths,
        10 Hz, 100 m."""
        args: dict[str, object] = {"elevations_deg": np.linspace(-30.67, 10.67, 32),
                                   "n_azimuth": 2170, "range_sigma": 0.02, "max_range": 100.0}
        args.update(overrides)
        return cls(**args)  # type: ignore[arg-type]

    @classmethod
    def named(cls, name: str, **overrides: object) -> SpinningLidarModel:
        """The model called ``name`` (one of ``HEADS``, each a constructor of the same name)
        with ``overrides``."""
        if name not in HEADS:
            raise InputFormatError(f"lidar: one of {', '.join(HEADS)}, got {name!r}")
        model: SpinningLidarModel = getattr(cls, name)(**overrides)
        return model

    @property
    def n_rings(self) -> int:
        """Number of lasers."""
        return int(self.elevations_deg.size)

    def beam_grid(self) -> tuple[Array, NDArray[np.int64], NDArray[np.int64]]:
        """Directions (A * R, 3) in the sensor frame, ring (A * R,), azimuth index (A * R,).

        Firing order: azimuth-major (all rings of azimuth 0, then azimuth 1, ...), which is
        also time order.
        """
        e = np.radians(self.elevations_deg)
        a = 2.0 * np.pi * np.arange(self.n_azimuth) / self.n_azimuth
        A, E = np.meshgrid(a, e, indexing="ij")
        d = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], axis=-1)
        ring = np.broadcast_to(np.arange(e.size), A.shape).reshape(-1).astype(np.int64)
        az = np.broadcast_to(np.arange(a.size)[:, None], A.shape).reshape(-1).astype(np.int64)
        return d.reshape(-1, 3), ring, az

    def response(self, reflectivity: Array) -> Array:
        """Reported intensity of physical reflectivity in [0, 1], before noise."""
        resp = self.reflectivity_response
        fn = RESPONSES[resp] if isinstance(resp, str) else resp
        return np.asarray(fn(np.asarray(reflectivity, dtype=np.float64)), dtype=np.float64)

    def scan(
        self, scene: Scene, T_world_lidar: ArrayLike, rng: np.random.Generator,
        stamp: float = 0.0,
    ) -> PointCloud:
        """One revolution from the fixed pose ``T_world_lidar`` (4, 4).

        The pose is held fixed for the whole sweep (no motion distortion; see
        :meth:`scan_moving` for that); per-point times ``stamp + revolution_s * j / n_azimuth``
        still say when each firing happened.
        Only valid returns are kept, in firing order; ``xyz`` is in the sensor frame.
        """
        T = se3.validate_transform(T_world_lidar, "T_world_lidar")
        d_l, ring, az = self.beam_grid()
        d_world = se3.transform_points(se3.make_transform(T[:3, :3], np.zeros(3)), d_l)
        r, refl, _ = _beam_returns(scene, T[:3, 3], d_world, self.max_range, self.min_range,
                                   self.range_sigma, rng)
        return self.returns_cloud(d_l, r, refl, ring, az, float(stamp), rng)

    def scan_moving(
        self, scene: Scene, trajectory: Trajectory, T_body_lidar: ArrayLike,
        rng: np.random.Generator, stamp: float = 0.0,
    ) -> PointCloud:
        """One revolution from a moving body: each firing from its own pose.

        Firing ``j`` happens at ``stamp + revolution_s * j / n_azimuth`` from
        ``trajectory.interpolate(t) @ T_body_lidar``; each point is given in the sensor frame
        *at its firing time* (what a driver without motion compensation reports), with
        that time in ``PointCloud.time``. The trajectory must cover the whole sweep.
        """
        T_bl = se3.validate_transform(T_body_lidar, "T_body_lidar")
        d_l, ring, az = self.beam_grid()
        t_fire = float(stamp) + self.revolution_s * np.arange(self.n_azimuth) / self.n_azimuth
        T_wl = trajectory.interpolate(t_fire) @ T_bl  # (A, 4, 4)
        R = T_wl[az, :3, :3]
        d_w = np.einsum("nij,nj->ni", R, d_l)
        o_w = np.ascontiguousarray(T_wl[az, :3, 3])
        r, refl, _ = _beam_returns(scene, o_w, d_w, self.max_range, self.min_range,
                                   self.range_sigma, rng)
        return self.returns_cloud(d_l, r, refl, ring, az, float(stamp), rng)

    def returns_cloud(
        self, d_l: Array, r: Array, refl: Array, ring: NDArray[np.int64],
        az: NDArray[np.int64], stamp: float, rng: np.random.Generator,
        reflectivity_sigma: float | None = None,
    ) -> PointCloud:
        """The point cloud of one sweep's beams from their (noisy) ranges.

        ``d_l`` (B, 3) unit beam directions in the sensor frame, ``r`` (B,) ranges (NaN: no
        valid return), ``refl`` (B,) physical reflectivity, ``ring``, ``az`` (B,) laser and
        azimuth index of each beam. Applies the reflectivity response and its noise (std
        ``reflectivity_sigma``, default the model's; clipped to [0, 1]) and keeps the valid
        returns with their firing times ``stamp + revolution_s * az / n_azimuth``.
        """
        sigma = self.reflectivity_sigma if reflectivity_sigma is None else reflectivity_sigma
        inten = self.response(refl)
        if sigma > 0:
            inten = inten + rng.normal(0.0, sigma, inten.shape)
        inten = np.clip(inten, 0.0, 1.0)
        ok = np.isfinite(r)
        times = stamp + self.revolution_s * az / self.n_azimuth
        return PointCloud(d_l[ok] * r[ok, None], inten[ok], ring[ok], times[ok], stamp,
                          self.frame)


def pushbroom_scans(
    scene: Scene,
    model: LrfModel,
    trajectory: Trajectory,
    T_body_lrf: ArrayLike,
    times: ArrayLike,
    rng: np.random.Generator,
) -> list[LaserScan]:
    """Scans of a 2D LRF riding on a moving body (push-broom).

    Each beam is cast from the LRF pose at its own firing time,
    ``T_world_body(t_beam) @ T_body_lrf`` with ``T_world_body`` from
    ``trajectory.interpolate``, so the scans carry the motion distortion of a real sensor and
    ``point_times`` says exactly when each beam fired.

    Args:
        scene: the world.
        model: the LRF.
        trajectory: poses ``T_world_body`` covering every beam time.
        T_body_lrf: (4, 4) mounting of the LRF on the body.
        times: (K,) scan start stamps, seconds.
        rng: range (and intensity) noise.

    Returns:
        K :class:`LaserScan` in the LRF frame, ``stamp = times[k]``.
    """
    T_bl = se3.validate_transform(T_body_lrf, "T_body_lrf")
    ts = np.asarray(times, dtype=np.float64).reshape(-1)
    if ts.size == 0:
        return []
    off = model.beam_offsets
    t_beam = (ts[:, None] + off[None, :]).reshape(-1)
    T_wb = trajectory.interpolate(t_beam)
    R_wl = np.einsum("nij,jk->nik", T_wb[:, :3, :3], T_bl[:3, :3])
    o_w = np.einsum("nij,j->ni", T_wb[:, :3, :3], T_bl[:3, 3]) + T_wb[:, :3, 3]
    d_l = np.tile(model.directions, (ts.size, 1))
    d_w = np.einsum("nij,nj->ni", R_wl, d_l)
    r, refl, _ = _beam_returns(scene, o_w, d_w, model.max_range, model.min_range,
                               model.range_sigma, rng)
    inten = model._intensity(refl, rng)
    n = off.size
    return [
        LaserScan(model.angles, r[k * n:(k + 1) * n], inten[k * n:(k + 1) * n],
                  float(ts[k]), model.frame, t_beam[k * n:(k + 1) * n])
        for k in range(ts.size)
    ]
