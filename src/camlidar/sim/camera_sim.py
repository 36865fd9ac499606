"""Camera images rendered by ray casting: Lambertian albedo, optional sun, noise, uint8.

Pixel ``(u, v)`` has its centre at integer coordinates (OpenCV convention); its ray is
``camera.unproject`` of that centre, so any model of :mod:`camlidar.geometry.camera`
(pinhole with distortion, fisheye) renders exactly as it projects.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from camlidar.data.sensors import Image
from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.sim.noise import add_pixel_noise, quantize_uint8
from camlidar.sim.raycast import RayHits, raycast
from camlidar.sim.scene import Scene

__all__ = ["MIN_IMAGE_SIDE", "check_image_size", "pixel_hits", "pixel_rays", "render",
           "shaded_intensity"]

Array = NDArray[np.float64]

# Smallest simulated image side: below it no method has a scene to match (the targetless
# costs refuse images under 2 x 2 pixels; a checkerboard needs tens of pixels).
MIN_IMAGE_SIDE = 16


def check_image_size(width: int, height: int, scenario: str) -> None:
    """Raise InputFormatError unless a ``scenario``'s images are at least
    :data:`MIN_IMAGE_SIDE` pixels each way."""
    if not (width >= MIN_IMAGE_SIDE and height >= MIN_IMAGE_SIDE):
        raise InputFormatError(
            f"{scenario}: width and height: expected at least {MIN_IMAGE_SIDE} pixels, got "
            f"{width} x {height}")


# Small memo of recent cameras' rays: scenarios render many frames with a few cameras, and
# undistorting every pixel again costs as much as the ray casting.
_RAY_MEMO: list[tuple[Any, int, Array]] = []
_MEMO_CAMERAS = 4
_MEMO_MAX_ELEMENTS = 16_000_000  # 128 MB per entry; bigger ray sets are not kept


def pixel_rays(camera: Any, supersample: int = 1) -> Array:
    """Unit rays of every (sub-)pixel in the camera frame: (H, W, k*k, 3), NaN without preimage.

    Sub-pixel samples of pixel ``(u, v)`` sit at ``(u + a, v + b)`` with
    ``a, b in (i + 0.5) / k - 0.5``, ``i = 0..k-1``, a regular grid centred on the pixel
    centre (an odd ``k`` includes the centre itself). The returned array is read-only.
    """
    k = int(supersample)
    if k < 1 or k != supersample:
        raise InputFormatError(f"supersample: expected an integer >= 1, got {supersample!r}")
    for i, (cam, kk, rays) in enumerate(_RAY_MEMO):
        if kk == k and (cam is camera or cam == camera):
            _RAY_MEMO.append(_RAY_MEMO.pop(i))  # most recently used last
            return rays
    w, h = int(camera.width), int(camera.height)
    offs = (np.arange(k) + 0.5) / k - 0.5
    vv, uu, bb, aa = np.meshgrid(
        np.arange(h, dtype=np.float64), np.arange(w, dtype=np.float64), offs, offs,
        indexing="ij",
    )
    uv = np.stack([(uu + aa).ravel(), (vv + bb).ravel()], axis=1)
    rays = np.asarray(camera.unproject(uv), dtype=np.float64).reshape(h, w, k * k, 3)
    rays.setflags(write=False)
    if rays.size <= _MEMO_MAX_ELEMENTS:
        _RAY_MEMO.append((camera, k, rays))
        del _RAY_MEMO[:-_MEMO_CAMERAS]
    return rays


def _cast(scene: Scene, rays_cam: Array, T_world_cam: Array) -> tuple[RayHits, Array]:
    """Cast (H, W, k*k, 3) camera rays from one pose (4, 4) or one pose a row (H, 4, 4)."""
    flat = rays_cam.reshape(-1, 3)
    if T_world_cam.ndim == 2:
        R = T_world_cam[:3, :3]
        d_world = se3.transform_points(se3.make_transform(R, np.zeros(3)), flat)
        return raycast(scene, T_world_cam[:3, 3], d_world), flat
    # a rolling shutter: every row from its own pose (its sub-pixel samples with it)
    per_row = rays_cam.reshape(rays_cam.shape[0], -1, 3)
    d_world = np.einsum("hij,hnj->hni", T_world_cam[:, :3, :3], per_row).reshape(-1, 3)
    origins = np.repeat(T_world_cam[:, :3, 3], per_row.shape[1], axis=0)
    return raycast(scene, origins, d_world), flat


def _poses(T_world_cam: ArrayLike, camera: Any) -> Array:
    """One validated (4, 4) pose, or (H, 4, 4) poses of the rows of a rolling shutter."""
    T = np.asarray(T_world_cam, dtype=np.float64)
    if T.ndim == 3:
        if T.shape[0] != int(camera.height):
            raise InputFormatError(
                f"T_world_cam: {T.shape[0]} row poses for an image of {camera.height} rows"
            )
        return np.stack([se3.validate_transform(t, "T_world_cam") for t in T])
    return se3.validate_transform(T, "T_world_cam")


def pixel_hits(scene: Scene, camera: Any, T_world_cam: ArrayLike) -> RayHits:
    """Ray hits of every pixel centre, (H * W) rays in row-major order (index v * W + u)."""
    T = _poses(T_world_cam, camera)
    hits, _ = _cast(scene, pixel_rays(camera, 1), T)
    return hits


def _shade(
    scene: Scene,
    camera: Any,
    T: Array,
    gain: float,
    offset: float,
    light_dir_world: ArrayLike | None,
    ambient: float,
    k: int,
    background: float,
) -> tuple[Array, Array, RayHits]:
    """(H, W) noise-free intensity of :func:`render`, its (H, W, k*k, 3) rays and their hits."""
    for name, val in (("gain", gain), ("offset", offset), ("ambient", ambient),
                      ("background", background)):
        if not np.isfinite(val):
            raise InputFormatError(f"render {name}: not finite")
    if not 0.0 <= ambient <= 1.0:
        raise InputFormatError(f"render ambient: must be in [0, 1], got {ambient}")
    rays = pixel_rays(camera, k)
    h, w = rays.shape[:2]
    hits, _ = _cast(scene, rays, T)
    if light_dir_world is None:
        shade = np.ones(len(hits))
    else:
        l_w = np.asarray(light_dir_world, dtype=np.float64)
        if l_w.shape != (3,) or not np.linalg.norm(l_w) > 0:
            raise InputFormatError("render light_dir_world: expected a non-zero 3-vector")
        l_w = l_w / np.linalg.norm(l_w)
        n = hits.normal
        cos = n[:, 0] * l_w[0] + n[:, 1] * l_w[1] + n[:, 2] * l_w[2]
        shade = ambient + (1.0 - ambient) * np.maximum(cos, 0.0)
    with np.errstate(invalid="ignore"):
        value = np.clip(offset + gain * hits.albedo * shade, 0.0, 1.0)
    value = np.where(hits.hit, value, float(np.clip(background, 0.0, 1.0)))
    return value.reshape(h, w, k * k).mean(axis=2), rays, hits


def shaded_intensity(
    scene: Scene,
    camera: Any,
    T_world_cam: ArrayLike,
    *,
    gain: float = 1.0,
    offset: float = 0.0,
    light_dir_world: ArrayLike | None = None,
    ambient: float = 0.3,
    supersample: int = 1,
    background: float = 0.5,
) -> Array:
    """(H, W) float64 grey level in [0, 1] that :func:`render` adds its noise to and quantises.

    Same arguments and shading as :func:`render`; for studies that ray cast a view once and
    draw its pixel noise many times.
    """
    T = _poses(T_world_cam, camera)
    intensity, _, _ = _shade(scene, camera, T, gain, offset, light_dir_world, ambient,
                             int(supersample), background)
    return intensity


def render(
    scene: Scene,
    camera: Any,
    T_world_cam: ArrayLike,
    *,
    gain: float = 1.0,
    offset: float = 0.0,
    light_dir_world: ArrayLike | None = None,
    ambient: float = 0.3,
    noise_sigma: float = 0.0,
    rng: np.random.Generator | None = None,
    supersample: int = 1,
    background: float = 0.5,
    stamp: float = 0.0,
) -> tuple[Image, Array]:
    """Grey image and depth map of the scene seen from ``T_world_cam``.

    Per ray, ``I = clip(offset + gain * albedo * shade, 0, 1)`` with
    ``shade = ambient + (1 - ambient) * max(0, n . l)`` where ``n`` is the surface normal
    facing the camera and ``l`` the unit vector *towards* the light (``light_dir_world``,
    world frame); without a light ``shade = 1`` (uniform lighting). Rays that miss show
    ``background``. The ``k x k`` samples of a pixel (``supersample = k``) are averaged, then
    Gaussian noise of std ``noise_sigma`` (intensity units) is added, the result clipped and
    rounded to uint8.

    Args:
        scene: what to render.
        camera: a model from :mod:`camlidar.geometry.camera`.
        T_world_cam: (4, 4) pose of the camera optical frame in the world, or (H, 4, 4) one
            pose per image row (a rolling shutter: row ``v``'s pixels are cast from
            ``T_world_cam[v]``).
        rng: needed when ``noise_sigma > 0``.
        stamp: exposure time written into the image.

    Returns:
        ``(image, depth)``: the :class:`Image` (uint8, frame ``camera.frame``) and depth
        (H, W) float64: z of the surface seen through each pixel centre, in the camera frame,
        metres; inf where the ray hits nothing.
    """
    T = _poses(T_world_cam, camera)
    k = int(supersample)
    intensity, rays, hits = _shade(scene, camera, T, gain, offset, light_dir_world, ambient,
                                   k, background)
    h, w = rays.shape[:2]
    intensity = add_pixel_noise(intensity, noise_sigma, rng)
    image = Image(quantize_uint8(intensity), stamp=float(stamp), frame=camera.frame)

    if k % 2 == 1:
        centre = (k * k) // 2
        z_cam = rays[:, :, centre, 2]
        rng_c = hits.range.reshape(h, w, k * k)[:, :, centre]
    else:
        centre_hits, _ = _cast(scene, pixel_rays(camera, 1), T)
        z_cam = pixel_rays(camera, 1)[:, :, 0, 2]
        rng_c = centre_hits.range.reshape(h, w)
    with np.errstate(invalid="ignore"):
        depth = np.where(np.isfinite(rng_c), rng_c * z_cam, np.inf)
    return image, depth
