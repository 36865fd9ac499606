"""Plain vectorised numpy versions of the fused kernels (the baseline tests compare against).

Same semantics and the same float32 arithmetic order as
:mod:`camlidar.costs.projection_kernel`, one candidate at a time. Histogram images are
uint16 fixed point (:func:`~camlidar.costs.projection_kernel.quantise_image`) and the
bilinear weights integers, so every sample is an exact integer in units of ``2**-fb`` bin,
every soft vote an exact multiple of ``2**-fb``, and the float64 sums do not depend on the
order of the additions: ``np.bincount`` here and the kernel's packed integer votes give the
same bits.

:func:`joint_histogram_float` is the other baseline: the same histogram as one would write
it without the kernel in mind — float32 image, float32 projection and bilinear weights, no
fixed point — which agrees with the kernel's to the quantisation (a 2**-11 bin image step,
a 2**-9 pixel weight step), not to the bit.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from camlidar.costs.projection_kernel import WEIGHT_BITS, ZMIN, image_frac_bits

__all__ = [
    "edge_sums_numpy",
    "fixed_point_samples",
    "joint_histogram_float",
    "joint_histogram_numpy",
    "nearest_bin",
    "sample_points",
]


def _sample(
    P: NDArray[np.float32],
    T: NDArray[np.float32],
    intr: NDArray[np.float32],
    img: NDArray[np.float32],
) -> tuple[NDArray[np.bool_], NDArray[np.float32]]:
    """(N,) mask of points that vote and (n_vote,) bilinear image values at their pixels."""
    ok, _, _, g = sample_points(P, T, intr, img)
    return ok, g


def _project(
    P: NDArray[np.float32],
    T: NDArray[np.float32],
    intr: NDArray[np.float32],
    shape: tuple[int, ...],
) -> tuple[NDArray[np.bool_], NDArray[np.float32], NDArray[np.float32], int]:
    """(N,) mask of points in front and inside an (H, W) image, their (n_vote,) u, v."""
    px, py, pz = P[:, 0], P[:, 1], P[:, 2]
    z = T[2, 0] * px + T[2, 1] * py + T[2, 2] * pz + T[2, 3]
    x = T[0, 0] * px + T[0, 1] * py + T[0, 2] * pz + T[0, 3]
    y = T[1, 0] * px + T[1, 1] * py + T[1, 2] * pz + T[1, 3]
    front = z > ZMIN
    with np.errstate(divide="ignore", invalid="ignore"):
        iz = np.float32(1.0) / np.where(front, z, np.float32(1.0))
    u = intr[0] * (x * iz) + intr[2]
    v = intr[1] * (y * iz) + intr[3]
    H, W = shape
    ok = front & (u >= 0) & (u < np.float32(W - 1)) & (v >= 0) & (v < np.float32(H - 1))
    return ok, u[ok], v[ok], W


def sample_points(
    P: NDArray[np.float32],
    T: NDArray[np.float32],
    intr: NDArray[np.float32],
    img: NDArray[np.float32],
) -> tuple[NDArray[np.bool_], NDArray[np.float32], NDArray[np.float32], NDArray[np.float32]]:
    """Which points vote and where: (N,) mask, (n_vote,) u, v (pixels) and image values.

    ``P`` (N, 3) float32 lidar points, ``T`` (3, 4) float32 ``T_cam_lidar`` rows, ``intr``
    (4,) fx, fy, cx, cy, ``img`` (H, W) float32 — the edge kernel's exact float32
    arithmetic (the histogram kernel samples in fixed point: :func:`fixed_point_samples`).
    """
    ok, u, v, W = _project(P, T, intr, img.shape)
    u0 = u.astype(np.int64)
    v0 = v.astype(np.int64)
    a = u - u0.astype(np.float32)
    b = v - v0.astype(np.float32)
    flat = img.reshape(-1)
    q = v0 * W + u0
    g0 = flat[q] + a * (flat[q + 1] - flat[q])
    g1 = flat[q + W] + a * (flat[q + W + 1] - flat[q + W])
    return ok, u, v, (g0 + b * (g1 - g0)).astype(np.float32)


def fixed_point_samples(
    P: NDArray[np.float32],
    T: NDArray[np.float32],
    intr: NDArray[np.float32],
    img: NDArray[np.uint16],
) -> tuple[NDArray[np.bool_], NDArray[np.float32], NDArray[np.float32], NDArray[np.int64]]:
    """The histogram kernel's sampling: (N,) mask, (n_vote,) u, v and fixed-point samples.

    ``img`` (H, W) uint16 in units of ``2**-k`` grey bin (``quantise_image`` with ``ny``
    bins, ``k`` = ``image_frac_bits(ny)``); the samples ``g`` are exact integers in units of
    ``2**-fb`` bin, ``fb = k + 16``, in [0, (ny - 1) 2**fb]: the u-then-v bilinear
    interpolation with weights rounded to ``2**-8`` pixel, in integers.
    """
    ok, u, v, W = _project(P, T, intr, img.shape)
    # int32 where it fits (pixel values < 2**16, the u-interpolation < 2**24), int64 for
    # the last step (< 2**32).
    u0 = np.minimum(u.astype(np.int32), np.int32(W - 2))
    v0 = np.minimum(v.astype(np.int32), np.int32(img.shape[0] - 2))
    scale, half = np.float32(1 << WEIGHT_BITS), np.float32(0.5)
    a = ((u - u0.astype(np.float32)) * scale + half).astype(np.int32)
    b = ((v - v0.astype(np.float32)) * scale + half).astype(np.int64)
    flat = img.reshape(-1)
    q = v0 * np.int32(W) + u0
    i00, i01 = flat[q].astype(np.int32), flat[q + 1].astype(np.int32)
    i10, i11 = flat[q + W].astype(np.int32), flat[q + W + 1].astype(np.int32)
    g0 = (i00 << WEIGHT_BITS) + (i01 - i00) * a
    g1 = (i10 << WEIGHT_BITS) + (i11 - i10) * a
    g = (g0.astype(np.int64) << WEIGHT_BITS) + (g1 - g0).astype(np.int64) * b
    return ok, u, v, np.asarray(g, dtype=np.int64)


def _frac_bits(ny: int) -> int:
    """Fraction bits of a fixed-point sample (``fixed_point_samples``) at ``ny`` bins."""
    return int(image_frac_bits(int(ny))) + 2 * WEIGHT_BITS


def nearest_bin(g: NDArray[np.int64], ny: int) -> NDArray[np.int64]:
    """(n,) nearest grey bin in [0, ny) of fixed-point samples ``g`` (halves round up)."""
    fb = _frac_bits(ny)
    return (g + (np.int64(1) << (fb - 1))) >> fb


def joint_histogram_numpy(
    P: NDArray[np.float32],
    xbin: NDArray[np.uint8],
    T_cam_lidar: NDArray[np.float32],
    intr: NDArray[np.float32],
    img: NDArray[np.uint16],
    nx: int,
    ny: int,
    soft: bool = True,
) -> NDArray[np.float64]:
    """(nx, ny) joint histogram of one scan–image pair.

    Args:
        P: (N, 3) float32 points in the lidar frame.
        xbin: (N,) reflectivity bins in [0, nx).
        T_cam_lidar: (3, 4) float32 rows of the candidate transform.
        intr: (4,) float32 fx, fy, cx, cy.
        img: (H, W) uint16 fixed-point grey image (``quantise_image`` with ``ny`` bins).
        soft: split each vote linearly between the two grey bins around the sample
            (1 - f to bin floor(g), f to the next; the top grey value votes wholly into
            the top bin); otherwise vote into the nearest bin.
    """
    ok, _, _, g = fixed_point_samples(P, T_cam_lidar, intr, img)
    row = xbin[ok].astype(np.int64) * ny
    hist: NDArray[np.float64]
    if soft:
        fb = _frac_bits(ny)
        j = g >> fb  # the lower of the two bins (0..ny-1)
        f = g & ((np.int64(1) << fb) - 1)  # in units of 2**-fb; 0 in the top bin
        # Integer weights below 2**53 are exact float64; so are their sums (< MAX_VOTES).
        low = np.bincount(row + j, weights=((np.int64(1) << fb) - f).astype(np.float64),
                          minlength=nx * ny)
        up = np.bincount(row + j + 1, weights=f.astype(np.float64), minlength=nx * ny + 1)
        hist = np.asarray((low + up[: nx * ny]) * (1.0 / float(1 << fb)), dtype=np.float64)
    else:
        counts = np.bincount(row + nearest_bin(g, ny), minlength=nx * ny)
        hist = counts.astype(np.float64)
    return hist.reshape(nx, ny)


def joint_histogram_float(
    P3: NDArray[np.float32],
    xbin: NDArray[np.uint8],
    T_cam_lidar: NDArray[np.float32],
    intr: NDArray[np.float32],
    img: NDArray[np.float32],
    nx: int,
    ny: int,
    soft: bool = True,
) -> NDArray[np.float64]:
    """(nx, ny) joint histogram of one scan–image pair, in plain float32 (no fixed point).

    Args:
        P3: (3, N) float32 points in the lidar frame, x, y, z rows.
        xbin: (N,) reflectivity bins in [0, nx).
        T_cam_lidar: (3, 4) float32 rows of the candidate transform.
        intr: (4,) float32 fx, fy, cx, cy.
        img: (H, W) float32 grey image in grey-bin units, [0, ny - 1].
        soft: split each vote linearly between the two grey bins around the bilinear
            sample ``g`` (1 - f to bin floor(g), f to the next; the top value wholly to the
            top bin); otherwise vote into the nearest bin.

    The statistic of :func:`joint_histogram_numpy` and the kernel, with the float sample in
    place of the fixed-point one: points with z <= ``ZMIN`` or outside [0, W - 1) x
    [0, H - 1) do not vote. The pixel coordinates come from one (3, 3) @ (3, N) product
    with ``K`` folded into the transform (BLAS: call it with BLAS limited to one thread).
    """
    fx, fy, cx, cy = (np.float32(c) for c in intr)
    K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], dtype=np.float32)
    KT = K @ np.asarray(T_cam_lidar, dtype=np.float32)
    C = KT[:, :3] @ P3
    C += KT[:, 3:4]
    uz, vz, z = C
    front = z > ZMIN
    np.copyto(z, np.float32(1.0), where=~front)  # points behind are dropped below
    uz /= z
    vz /= z
    H, W = img.shape
    ok = front & (uz >= 0) & (uz < np.float32(W - 1)) & (vz >= 0) & (vz < np.float32(H - 1))
    a, u0 = np.modf(uz[ok])
    b, v0 = np.modf(vz[ok])
    if H * W < 1 << 24:  # the pixel index is exact in float32: one pass fewer
        q = (v0 * np.float32(W) + u0).astype(np.intp)
    else:
        q = v0.astype(np.intp) * W + u0.astype(np.intp)
    flat = img.reshape(-1)
    g0 = flat[q]
    g0 += a * (flat[q + 1] - g0)
    q += W
    g1 = flat[q]
    g1 += a * (flat[q + 1] - g1)
    g1 -= g0
    g1 *= b
    g = g0 + g1
    row = xbin[ok].astype(np.intp) * ny
    if not soft:
        j = (g + np.float32(0.5)).astype(np.intp)
        return np.bincount(row + j, minlength=nx * ny).astype(np.float64).reshape(nx, ny)
    j = np.minimum(g, np.float32(ny - 2)).astype(np.intp)  # g >= 0: truncation is floor
    f = g - j.astype(np.float32)
    cell = row + j
    # Votes 1 - f to the cell and f to the next grey bin: counts minus fractions, plus the
    # fractions shifted by one bin (j + 1 <= ny - 1 stays in the row).
    sf = np.bincount(cell, weights=f, minlength=nx * ny)
    hist = np.bincount(cell, minlength=nx * ny).astype(np.float64)
    hist -= sf
    hist[1:] += sf[:-1]
    return hist.reshape(nx, ny)


def edge_sums_numpy(
    P: NDArray[np.float32],
    w: NDArray[np.float32],
    T_cam_lidar: NDArray[np.float32],
    intr: NDArray[np.float32],
    img: NDArray[np.float32],
) -> tuple[float, float]:
    """(sum of w * edge, sum of w) over the weighted points that project into the image."""
    nz = w != 0
    ok, g = _sample(P[nz], T_cam_lidar, intr, img)
    ww = w[nz][ok]
    return float(np.sum(ww.astype(np.float64) * g)), float(np.sum(ww, dtype=np.float64))
