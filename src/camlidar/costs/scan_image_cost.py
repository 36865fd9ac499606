"""Targetless scan–image costs: the one joint-histogram core (MI, χ², NID) and edge alignment.

Both costs take *candidate* ``T_rig_lidar`` transforms, a batch (M, 4, 4) at a time, and
return (M,) scores to maximise. For pair k (one frame seen by camera c) the candidate becomes
``T_cam_lidar = T_cam_rig[c] @ T_rig_lidar``; every pair's votes go into one histogram
(seed 002 §3.2: aggregating scans is what makes the cost smooth).

Preparation, done once: points far outside every camera's view at the reference transform
are dropped (a margin keeps those a rotated candidate may bring in), points become float32
and reflectivity a uint8 bin, images become uint16 fixed point in grey-bin units
(:func:`~camlidar.costs.projection_kernel.quantise_image`; undistorted first when the camera
has distortion, so the kernel only needs ``K``).
"""

from __future__ import annotations

import copy
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial
from typing import Any, TypeVar, cast

import cv2
import numpy as np
from numpy.typing import NDArray

from camlidar.costs import projection_kernel as pk
from camlidar.costs.laser_lines import (
    ANGULAR_GRID,
    RING_LINES,
    angular_order,
    contrast_grid,
    elevation,
    sweep_lines,
)
from camlidar.costs.reference import (
    edge_sums_numpy,
    fixed_point_samples,
    joint_histogram_numpy,
    nearest_bin,
)
from camlidar.costs.statistics import (
    STATISTICS,
    gaussian_kernel_weights,
    score,
    silverman_bandwidth,
    smooth_histogram,
)
from camlidar.data.rolling_shutter import camera_rows, points_at_row_times
from camlidar.data.scan_image import ScanImageObservations
from camlidar.errors import CalibrationError, InputFormatError, InsufficientDataError
from camlidar.geometry import se3
from camlidar.geometry.camera import FisheyeCamera, PinholeCamera

__all__ = [
    "EdgeCost",
    "HistogramCost",
    "PrepCache",
    "PreparedPairs",
    "angular_edge_weights",
    "local_contrast",
    "prepare_pairs",
    "range_edge_weights",
    "sweep_lines",
    "visibility_mask",
]

F64 = NDArray[np.float64]
F32 = NDArray[np.float32]
_Pixel = TypeVar("_Pixel", np.float32, np.uint16)
_T = TypeVar("_T")


@dataclass(frozen=True, eq=False)
class PreparedPairs:
    """Scan–image pairs flattened for the kernels.

    Attributes:
        P: (N, 3) float32 lidar points of all pairs.
        intensity: (N,) float64 reflectivity (NaN when the cloud has none).
        weight: (N,) float32 range-discontinuity weight (for the edge cost).
        starts: (n_pairs + 1,) point offsets.
        pair_camera: (n_pairs,) camera index of each pair.
        intr: (n_pairs, 4) float32 fx, fy, cx, cy.
        grey: list of (H, W) float32 grey images in [0, 1], one per pair.
        T_cam_rig: (n_cameras, 4, 4).
        labels: (n_pairs,) frame label and camera frame of each pair.
        source: (N,) index of each point in the frames' clouds laid end to end (frame 0's
            points first), or None: what :meth:`with_intensity` reads another reflectivity by.
        frames_without_lines: how many of the frames' clouds had no laser lines
            (:func:`~camlidar.costs.laser_lines.contrast_grid`), taken by angle instead.
        twist: (n_pairs, 6) the lidar's velocity ``(v, omega)`` (m/s, rad/s, lidar frame)
            at each pair's image time (``ScanImageFrame.lidar_twist_at_image``), or None
            when some frame lacks it.
        pair_motion: (n_pairs, 4, 4) a further motion of each pair's points before the
            candidate (:meth:`with_clock_offset`), or None (identity).
        rolling_shutter_s: the readout time ``P`` was corrected for
            (:meth:`with_rolling_shutter`), 0 for none.
        P_global_shutter: (N, 3) the points before that correction, or None.
        cameras: the camera models (by ``pair_camera``) the images were taken with, before
            any undistortion: a rolling shutter's rows are theirs; () when not known.
    """

    P: F32
    intensity: F64
    weight: F32
    starts: NDArray[np.int64]
    pair_camera: NDArray[np.int64]
    intr: F32
    grey: list[F32]
    T_cam_rig: F64
    labels: list[str]
    source: NDArray[np.int64] | None = None
    frames_without_lines: int = 0
    twist: F64 | None = None
    pair_motion: F64 | None = None
    rolling_shutter_s: float = 0.0
    P_global_shutter: F32 | None = None
    cameras: tuple[Any, ...] = ()

    def with_intensity(self, obs: ScanImageObservations) -> PreparedPairs:
        """The same pairs with the reflectivity of ``obs``'s clouds (same frames and points,
        e.g. another feature of the same returns; NaN where a cloud has none)."""
        if self.source is None:
            raise InputFormatError("these pairs do not record their points' source")
        clouds = [fr.cloud for fr in obs.frames]
        n = sum(c.xyz.shape[0] for c in clouds)
        if self.source.size and int(self.source.max()) >= n:
            raise InputFormatError(
                "with_intensity: the observations have fewer points than the pairs"
            )
        inten = np.concatenate([
            np.asarray(c.intensity, dtype=np.float64) if c.intensity is not None
            else np.full(c.xyz.shape[0], np.nan) for c in clouds
        ])
        return replace(self, intensity=inten[self.source])

    @property
    def n_pairs(self) -> int:
        """Number of scan–image pairs."""
        return int(self.pair_camera.size)

    def with_clock_offset(self, offset_s: float) -> PreparedPairs:
        """The same pairs with every image taken ``offset_s`` seconds later on the lidar's
        clock than its stamp says: pair k's points move by ``se3_exp(-offset_s * twist[k])``
        into the lidar frame of then (first order in the offset: the velocity is taken as
        constant over it). Raises InputFormatError when the pairs have no twists."""
        if self.twist is None:
            raise InputFormatError(
                "a clock offset needs the lidar's motion at each image "
                "(ScanImageFrame.lidar_twist_at_image)"
            )
        motion = np.stack([se3.se3_exp(-float(offset_s) * xi) for xi in self.twist])
        return replace(self, pair_motion=motion)

    def with_rolling_shutter(self, readout_s: float, T_rig_lidar: F64) -> PreparedPairs:
        """The same pairs seen by rolling-shutter cameras (:mod:`camlidar.data.rolling_shutter`).

        Each point moves into the lidar frame of the instant its image row was exposed,
        ``row * readout_s / H`` after the image's time, with its pair's ``twist``; the rows
        are where ``T_rig_lidar`` (and ``pair_motion``) project the points through the
        camera's own model (``cameras``: the sensor's rows, distortion included; without
        models, the undistorted image's). Always from the uncorrected points, so calling it
        again at a better estimate replaces the correction; ``readout_s = 0`` undoes it.
        Raises InputFormatError when the pairs have no twists.
        """
        base = self.P if self.P_global_shutter is None else self.P_global_shutter
        if readout_s == 0.0:
            return replace(self, P=base, rolling_shutter_s=0.0, P_global_shutter=None)
        if self.twist is None:
            raise InputFormatError(
                "a rolling shutter needs the lidar's motion at each image "
                "(ScanImageFrame.lidar_twist_at_image)"
            )
        Tk = self.pair_transforms(T_rig_lidar)[0].astype(np.float64)
        P64 = base.astype(np.float64)
        out = np.empty_like(P64)
        for k in range(self.n_pairs):
            a, b = int(self.starts[k]), int(self.starts[k + 1])
            rows_of, height = self._rows_of(k, Tk[k])
            out[a:b] = points_at_row_times(P64[a:b], self.twist[k], rows_of, height,
                                           readout_s)
        return replace(self, P=out.astype(np.float32), rolling_shutter_s=float(readout_s),
                       P_global_shutter=base)

    def _rows_of(self, k: int, T_cam_lidar: F64) -> tuple[Callable[[F64], F64], int]:
        """Pair k's (N, 3) lidar points -> (N,) sensor rows under its (3, 4)
        ``T_cam_lidar``, and the sensor's height in rows."""
        cam = self.cameras[int(self.pair_camera[k])] if self.cameras else None
        height = int(cam.height) if cam is not None else self.grey[k].shape[0]
        return partial(_camera_rows, T_cam_lidar, self.intr[k], cam), height

    def mean_row_fraction(self, T_rig_lidar: F64) -> float:
        """The mean of ``row / H`` over the points ``T_rig_lidar`` (and ``pair_motion``)
        projects onto a sensor row (``0 <= row < H``): where in the readout the points lie
        on average, e.g. 0.6 when they fill the lower part of the images. NaN for none."""
        Tk = self.pair_transforms(T_rig_lidar)[0].astype(np.float64)
        total, count = 0.0, 0
        for k in range(self.n_pairs):
            a, b = int(self.starts[k]), int(self.starts[k + 1])
            rows_of, height = self._rows_of(k, Tk[k])
            frac = rows_of(self.P[a:b].astype(np.float64)) / height
            on = (frac >= 0.0) & (frac < 1.0)  # False for NaN
            total += float(frac[on].sum())
            count += int(on.sum())
        return total / count if count else float("nan")

    def pair_transforms(self, T_rig_lidar: F64) -> NDArray[np.float32]:
        """(M, 4, 4) candidates -> (M, n_pairs, 3, 4) float32 ``T_cam_lidar`` per pair
        (times ``pair_motion`` when set)."""
        Tr = np.asarray(T_rig_lidar, dtype=np.float64).reshape(-1, 4, 4)
        # (n_cam, 3, 4) @ (M, 1, 4, 4) -> (M, n_cam, 3, 4): a stacked matmul, about 2 us
        # less than einsum (of about 0.6 ms a full evaluation at 10^5 points).
        Tc = np.matmul(self.T_cam_rig[:, :3, :], Tr[:, None])[:, self.pair_camera]
        if self.pair_motion is not None:
            Tc = np.matmul(Tc, self.pair_motion[None])
        return np.ascontiguousarray(Tc, dtype=np.float32)


def _camera_rows(T_cam_lidar: NDArray[Any], intr: NDArray[Any], cam: Any, p: F64) -> F64:
    """(N, 3) lidar points -> (N,) image rows under the (3, 4) ``T_cam_lidar``: through the
    camera model ``cam`` (:func:`~camlidar.data.rolling_shutter.camera_rows`), or the pinhole
    ``intr`` (fx, fy, cx, cy) of the undistorted image without one."""
    if cam is not None:
        return camera_rows(T_cam_lidar, cam, p)
    T = np.asarray(T_cam_lidar, dtype=np.float64)
    y = T[1, 0] * p[:, 0] + T[1, 1] * p[:, 1] + T[1, 2] * p[:, 2] + T[1, 3]
    z = T[2, 0] * p[:, 0] + T[2, 1] * p[:, 1] + T[2, 2] * p[:, 2] + T[2, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(z > float(pk.ZMIN), float(intr[1]) * y / z + float(intr[3]), np.nan)


def _pinhole_image(cam: object, grey: F32) -> tuple[F32, F64]:
    """Grey image as seen by a distortion-free pinhole, and that pinhole's K (3, 3).

    A pinhole camera keeps its K and is undistorted in place. A fisheye camera is
    resampled into a pinhole of the same image size whose K OpenCV chooses so that every
    pixel of it lies inside the fisheye image (``balance = 0``): the kernels then see a
    pinhole image with no empty border, at the cost of the fisheye's outer ring, where the
    equidistant periphery could not be held by one pinhole anyway.
    """
    if grey.ndim != 2 or grey.shape[0] < 2 or grey.shape[1] < 2:
        # the kernels sample 2 x 2 pixel neighbourhoods, and read pixel 0's for a point
        # that does not vote
        raise InputFormatError(
            f"camera {getattr(cam, 'frame', '?')}: image of shape {tuple(grey.shape)}: the "
            "targetless costs need a grey image of at least 2 x 2 pixels"
        )
    if isinstance(cam, FisheyeCamera):
        K = np.asarray(cam.K, dtype=np.float64)
        D = np.asarray(cam.dist, dtype=np.float64).reshape(4, 1)
        size = (int(cam.width), int(cam.height))
        K_pin = cv2.fisheye.estimateNewCameraMatrixForUndistortRectify(
            K, D, size, np.eye(3), balance=0.0
        )
        K_pin = np.asarray(K_pin, dtype=np.float64)
        map_x, map_y = cv2.fisheye.initUndistortRectifyMap(
            K, D, np.eye(3), K_pin, size, cv2.CV_32FC1
        )
        grey = cv2.remap(
            np.asarray(grey, dtype=np.float32), map_x, map_y, cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REPLICATE,
        )
        return np.ascontiguousarray(grey, dtype=np.float32), K_pin
    if not isinstance(cam, PinholeCamera):
        raise InputFormatError(
            f"camera {getattr(cam, 'frame', '?')}: targetless costs support pinhole and "
            f"fisheye cameras, got {type(cam).__name__}"
        )
    K = np.asarray(cam.K, dtype=np.float64)
    if np.any(cam.dist != 0):
        grey = cv2.undistort(grey, K, np.asarray(cam.dist, dtype=np.float64), None, K)
    return np.ascontiguousarray(grey, dtype=np.float32), K


def _line_neighbours(r: F64, az: F64, line: NDArray[np.int64]) -> tuple[F64, F64]:
    """Ranges of the previous and next point of the same line (NaN where there is none)."""
    n = r.size
    order = np.lexsort((az, line))
    rs, azs, ls = r[order], az[order], line[order]
    prev_s = np.full(n, np.nan)
    next_s = np.full(n, np.nan)
    if n > 1:
        adj = (ls[1:] == ls[:-1]) & (
            np.abs(np.angle(np.exp(1j * (azs[1:] - azs[:-1])))) < np.radians(2.0)
        )
        prev_s[1:] = np.where(adj, rs[:-1], np.nan)
        next_s[:-1] = np.where(adj, rs[1:], np.nan)
    prev = np.empty(n)
    nxt = np.empty(n)
    prev[order] = prev_s
    nxt[order] = next_s
    return prev, nxt


def _vertical_neighbours(xyz: F64, r: F64, az: F64, line: NDArray[np.int64]) -> tuple[F64, F64]:
    """Ranges of the nearest-azimuth points (within 0.5°) of the lines below and above."""
    n = r.size
    below = np.full(n, np.nan)
    above = np.full(n, np.nan)
    el = np.arctan2(xyz[:, 2], np.hypot(xyz[:, 0], xyz[:, 1]))
    ids = np.unique(line)
    if ids.size < 2:
        return below, above
    members = {int(i): np.flatnonzero(line == i) for i in ids}
    by_el = ids[np.argsort([np.median(el[members[int(i)]]) for i in ids])]
    for lo_id, hi_id in itertools.pairwise(by_el):
        a, b = members[int(lo_id)], members[int(hi_id)]
        for src, dst, out in ((a, b, above), (b, a, below)):
            dst_sorted = dst[np.argsort(az[dst])]
            if dst_sorted.size < 2:
                continue
            k = np.clip(np.searchsorted(az[dst_sorted], az[src]), 1, dst_sorted.size - 1)
            left, right = dst_sorted[k - 1], dst_sorted[k]
            pick = np.where(np.abs(az[src] - az[left]) < np.abs(az[src] - az[right]), left, right)
            close = np.abs(az[src] - az[pick]) < np.radians(0.5)
            out[src] = np.where(close, r[pick], np.nan)
    return below, above


def range_edge_weights(
    xyz: F64,
    ring: NDArray[np.int64] | None = None,
    gamma: float = 0.5,
    min_jump: float = 0.3,
    vertical: bool = True,
    step_ratio: float = 3.0,
) -> F32:
    """(N,) Levinson–Thrun depth-discontinuity weights of a cloud.

    ``w_i = max(r_n - r_i over neighbours n, 0) ** gamma``: near-side points of a range jump
    get the weight — the points an edge in the image should line up with. Neighbours are the
    previous and next points of the same sweep line (``ring`` when given, else the lines of
    the storage order, :func:`sweep_lines`), within 2° of azimuth, and with ``vertical`` the
    nearest-azimuth points of the lines just below and above, so that object tops count too.
    A cloud without laser lines (:func:`~camlidar.costs.laser_lines.contrast_grid`: not a
    sweep in firing order, no usable ring) gets :func:`angular_edge_weights` instead.

    A jump counts when it is at least ``min_jump`` metres and ``step_ratio`` times the range
    change to the opposite neighbour: a step, not the steady range growth along a surface
    seen at a grazing angle (the ground between rings, a wall along the street).
    """
    structure = contrast_grid(xyz, ring)
    if structure.kind == ANGULAR_GRID:
        return angular_edge_weights(xyz, gamma, min_jump, vertical, step_ratio)
    line = np.asarray(ring, dtype=np.int64) if structure.kind == RING_LINES else sweep_lines(xyz)
    return _line_edge_weights(xyz, line, gamma, min_jump, vertical, step_ratio)


def _line_edge_weights(
    xyz: F64, line: NDArray[np.int64], gamma: float = 0.5, min_jump: float = 0.3,
    vertical: bool = True, step_ratio: float = 3.0,
) -> F32:
    """:func:`range_edge_weights` of a cloud whose laser line of each point is ``line``."""
    r = np.linalg.norm(xyz, axis=1)
    az = np.arctan2(xyz[:, 1], xyz[:, 0])
    pairs = [_line_neighbours(r, az, line)]
    if vertical:
        pairs.append(_vertical_neighbours(xyz, r, az, line))
    return _jump_weights(r, pairs, gamma, min_jump, step_ratio)


# Nearest angular neighbours searched per point by angular_edge_weights: on a 64-line head
# (0.17 deg azimuth, 0.4 deg elevation steps) the lines above and below come after about
# four points of the point's own line.
_ANGULAR_NEIGHBOURS = 12
# Farthest neighbour angular_edge_weights takes, as the sweep lines' 2 deg along a line.
_MAX_NEIGHBOUR_RAD = math.radians(2.0)
# Left and right neighbours lie within atan(1/3) = 18 deg of the point's row: a line's own
# points, not the next line's a little along. Below and above lie within atan(1/0.6) = 59
# deg of its column, as wide as the lines' rule (the nearest point within 0.5 deg of
# azimuth on the next line, about 0.4 deg away on a 64-line head, whose lasers also sit at
# different azimuths). On shuffled KITTI drive 0005 (docs/targetless.md) 59 deg gave 8-10 / 10
# within 0.5 deg / 5 cm over mi, nid, chi2, one camera and the rig, 18 deg 7-9 / 10, 45 deg 8 / 10.
_ALONG_RATIO = 3.0
_ACROSS_RATIO = 0.6


def angular_edge_weights(
    xyz: F64,
    gamma: float = 0.5,
    min_jump: float = 0.3,
    vertical: bool = True,
    step_ratio: float = 3.0,
) -> F32:
    """(N,) :func:`range_edge_weights` of a cloud without laser lines, in any order.

    The neighbours come from the directions instead of the lines: of a point's 12 nearest
    neighbours in direction (a k-d tree over unit vectors) within 2°, the nearest to its
    left and to its right (within 18° of its row of elevation) and, with ``vertical``, the
    nearest below and above (within 59° of its column of azimuth). Order-free: a
    permutation of the cloud permutes the weights (but for neighbours at exactly equal
    distances on one side). On a regular sweep these are the lines' neighbours; on a real
    one mostly, not always (seen from the sensor's centre a laser line is no exact band of
    elevation).
    """
    from scipy.spatial import cKDTree

    P = np.asarray(xyz, dtype=np.float64)
    r = np.linalg.norm(P, axis=1)
    n = r.size
    sides = [np.full(n, np.nan) for _ in range(4)]  # left, right, below, above
    ok = np.flatnonzero(np.all(np.isfinite(P), axis=1) & (r > 0))
    if ok.size >= 2:
        u = P[ok] / r[ok, None]
        k = min(_ANGULAR_NEIGHBOURS + 1, ok.size)
        dist, nb = cKDTree(u).query(u, k=k)
        el = elevation(P[ok])
        az = np.arctan2(P[ok, 1], P[ok, 0])
        d_az = np.angle(np.exp(1j * (az[nb] - az[:, None]))) * np.cos(el)[:, None]
        d_el = el[nb] - el[:, None]
        # chord length of 2 deg; zero distance is the point itself (or a duplicate)
        near = (dist > 0) & (dist < 2.0 * math.sin(_MAX_NEIGHBOUR_RAD / 2.0))
        # A neighbour 18-31 deg off the row (the next line, a little along) is neither.
        along = np.abs(d_el) * _ALONG_RATIO < np.abs(d_az)
        across = np.abs(d_az) * _ACROSS_RATIO < np.abs(d_el)
        masks = (near & along & (d_az < 0), near & along & (d_az > 0),
                 near & across & (d_el < 0), near & across & (d_el > 0))
        rows = np.arange(ok.size)
        for side, m in zip(sides, masks, strict=True):
            first = np.argmax(m, axis=1)  # neighbours come sorted by distance
            side[ok] = np.where(m[rows, first], r[ok][nb[rows, first]], np.nan)
    pairs = [(sides[0], sides[1])]
    if vertical:
        pairs.append((sides[2], sides[3]))
    return _jump_weights(r, pairs, gamma, min_jump, step_ratio)


def _jump_weights(
    r: F64, pairs: list[tuple[F64, F64]], gamma: float, min_jump: float, step_ratio: float
) -> F32:
    """The weights of :func:`range_edge_weights` from each point's range ``r`` (N,) and the
    ranges of its opposite neighbours (``pairs`` of (N,) arrays, NaN where none)."""
    jump = np.zeros(r.size)
    with np.errstate(invalid="ignore"):
        for a, b in pairs:
            for near, far in ((a, b), (b, a)):
                j = near - r
                opposite = np.abs(np.where(np.isfinite(far), far - r, 0.0))
                ok = np.isfinite(j) & (j >= min_jump) & (j >= step_ratio * opposite)
                jump = np.where(ok, np.maximum(jump, j), jump)
    return np.asarray(jump**gamma, dtype=np.float32)


def _near_view(
    K: F64, width: int, height: int, T_cam_lidar: F64, xyz: F64, tan_margin: float
) -> NDArray[np.bool_]:
    """(N,) points in front of a pinhole camera (``K``, image size) within ``tan_margin``
    (tangent of the margin angle) of its image."""
    Pc = se3.transform_points(T_cam_lidar, xyz)
    z = Pc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        xn = Pc[:, 0] / z
        yn = Pc[:, 1] / z
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    lo_x, hi_x = (0 - cx) / fx - tan_margin, (width - cx) / fx + tan_margin
    lo_y, hi_y = (0 - cy) / fy - tan_margin, (height - cy) / fy + tan_margin
    return np.asarray((z > 0.2) & (xn > lo_x) & (xn < hi_x) & (yn > lo_y) & (yn < hi_y))


class PrepCache:
    """Per-frame and per-image preparation kept across calls on subsets of the same frames
    (the frame jackknife runs the method once per left-out frame): keyed by the identity of
    the objects it came from (a subset shares its frames' clouds and images) and the
    parameters, each entry holding those objects so that their ids stay theirs. Results are
    the same bits as without it: every entry depends only on its own objects."""

    def __init__(self) -> None:
        self._entries: dict[tuple[Any, ...], tuple[tuple[object, ...], Any]] = {}

    def __len__(self) -> int:
        """Entries held."""
        return len(self._entries)

    def get(self, kind: str, objs: tuple[object, ...], params: tuple[Any, ...],
            compute: Callable[[], _T]) -> _T:
        """``compute()`` the first time ``kind`` of ``objs`` with ``params`` is asked for."""
        key = (kind, tuple(id(o) for o in objs), params)
        hit = self._entries.get(key)
        if hit is None:
            hit = (objs, compute())
            self._entries[key] = hit
        return cast(_T, hit[1])


def cached(cache: PrepCache | None, kind: str, objs: tuple[object, ...],
           params: tuple[Any, ...], compute: Callable[[], _T]) -> _T:
    """``compute()`` through ``cache`` when one is given."""
    return compute() if cache is None else cache.get(kind, objs, params, compute)


@dataclass(frozen=True, eq=False)
class _FramePairs:
    """One frame's pairs (one per camera), as :func:`prepare_pairs` lays them out."""

    P: list[F32]
    intensity: list[F64]
    weight: list[F32]
    kept: list[NDArray[np.int64]]  # each pair's points, indices into the cloud as stored
    intr: list[list[float]]
    grey: list[F32]
    n_points: int
    without_lines: bool


def _frame_pairs(fr: Any, cameras: tuple[Any, ...], T_cam_rig: tuple[F64, ...], T_ref: F64,
                 tan_m: float, min_range: float, vertical_edges: bool) -> _FramePairs:
    xyz = fr.cloud.xyz
    inten = fr.cloud.intensity
    # A cloud without laser lines is put in scan-like order first: the result then does
    # not depend on how its points were stored, and the kernels keep their cache hits.
    # Its edge weights need no lines, so only the points near a camera get them.
    layout = contrast_grid(xyz, fr.cloud.ring).kind
    perm = angular_order(xyz) if layout == ANGULAR_GRID else None
    if perm is not None:
        xyz = xyz[perm]
        inten = None if inten is None else inten[perm]
    rng = np.linalg.norm(xyz, axis=1)
    views = [_pinhole_image(cam, img.grey())
             for cam, img in zip(cameras, fr.images, strict=False)]
    # Each camera's points in the lidar frame at its own image time (rig cameras on
    # separate clocks); the edge weights, a property of the sweep, stay the cloud's.
    xyz_cam = ([xyz] * len(cameras) if fr.T_lidar_at_image is None else
               [se3.transform_points(T, xyz) for T in fr.T_lidar_at_image])
    keeps = [
        _near_view(K, cam.width, cam.height, T_cam_rig[c] @ T_ref, xyz_cam[c], tan_m)
        & (rng > min_range)
        for c, (cam, (_, K)) in enumerate(zip(cameras, views, strict=False))
    ]
    if perm is None:
        line = (np.asarray(fr.cloud.ring, dtype=np.int64) if layout == RING_LINES
                else sweep_lines(xyz))
        wts = _line_edge_weights(xyz, line, vertical=vertical_edges)
    else:
        near = np.logical_or.reduce(keeps)
        wts = np.zeros(xyz.shape[0], dtype=np.float32)
        wts[near] = angular_edge_weights(xyz[near], vertical=vertical_edges)
    out = _FramePairs([], [], [], [], [], [], int(xyz.shape[0]), perm is not None)
    for c, (grey, K) in enumerate(views):
        keep = keeps[c]
        out.P.append(xyz_cam[c][keep].astype(np.float32))
        out.intensity.append(inten[keep] if inten is not None
                             else np.full(int(keep.sum()), np.nan))
        out.weight.append(wts[keep])
        kept = np.flatnonzero(keep)
        out.kept.append(kept if perm is None else perm[kept])
        out.intr.append([K[0, 0], K[1, 1], K[0, 2], K[1, 2]])
        out.grey.append(grey)
    return out


def prepare_pairs(
    obs: ScanImageObservations,
    T_rig_lidar_ref: F64,
    fov_margin_deg: float = 15.0,
    min_range: float = 1.0,
    vertical_edges: bool = True,
    cache: PrepCache | None = None,
) -> PreparedPairs:
    """Flatten every (frame, camera) pair, keeping points near that camera's view.

    A cloud without laser lines (:func:`~camlidar.costs.laser_lines.contrast_grid`) is
    taken in :func:`~camlidar.costs.laser_lines.angular_order` and weighted by
    :func:`angular_edge_weights`; ``source`` still indexes the clouds as stored.

    Args:
        obs: the observations.
        T_rig_lidar_ref: (4, 4) reference (initial) extrinsic used to pick the points.
        fov_margin_deg: points up to this angle outside the image are kept.
        min_range: points nearer than this (metres, from the lidar) are dropped (the vehicle).
        cache: keeps each frame's pairs for later calls on subsets of these frames.
    """
    T_ref = se3.validate_transform(T_rig_lidar_ref, "initial T_rig_lidar", tol=1e-5)
    Ps, Is, Ws, starts, cams, intr, greys, labels = [], [], [], [0], [], [], [], []
    srcs, base, without_lines = [], 0, 0
    twists: list[F64] | None = (
        [] if all(fr.lidar_twist_at_image is not None for fr in obs.frames) else None)
    tan_m = math.tan(math.radians(fov_margin_deg))
    params = (T_ref.tobytes(), np.stack(obs.T_cam_rig).tobytes(), float(fov_margin_deg),
              float(min_range), bool(vertical_edges))
    for fr in obs.frames:
        # a subset makes new frames, tuples and T_cam_rig of the same clouds, images and
        # cameras: those objects and the matrices' values are the key
        motion = None if fr.T_lidar_at_image is None else np.stack(fr.T_lidar_at_image)
        fp = cached(cache, "frame pairs", (fr.cloud, *fr.images, *obs.cameras),
                    (*params, None if motion is None else motion.tobytes()),
                    partial(_frame_pairs, fr, obs.cameras, obs.T_cam_rig, T_ref, tan_m,
                            min_range, vertical_edges))
        without_lines += fp.without_lines
        for c, cam in enumerate(obs.cameras):
            Ps.append(fp.P[c])
            Is.append(fp.intensity[c])
            Ws.append(fp.weight[c])
            srcs.append(base + fp.kept[c])
            starts.append(starts[-1] + int(fp.P[c].shape[0]))
            cams.append(c)
            intr.append(fp.intr[c])
            greys.append(fp.grey[c])
            if twists is not None:
                assert fr.lidar_twist_at_image is not None
                twists.append(np.asarray(fr.lidar_twist_at_image[c], dtype=np.float64))
            labels.append(f"{fr.label} {cam.frame}".strip())
        base += fp.n_points
    if starts[-1] == 0:
        raise InsufficientDataError(
            "no lidar point falls in or near any camera image at the initial extrinsic: "
            "check the initial guess and that the cameras and the lidar overlap"
        )
    return PreparedPairs(
        P=np.ascontiguousarray(np.concatenate(Ps), dtype=np.float32),
        intensity=np.concatenate(Is).astype(np.float64),
        weight=np.ascontiguousarray(np.concatenate(Ws), dtype=np.float32),
        starts=np.asarray(starts, dtype=np.int64),
        pair_camera=np.asarray(cams, dtype=np.int64),
        intr=np.asarray(intr, dtype=np.float32),
        grey=greys,
        T_cam_rig=np.stack([np.asarray(T) for T in obs.T_cam_rig]),
        labels=labels,
        source=np.concatenate(srcs).astype(np.int64),
        frames_without_lines=without_lines,
        twist=None if twists is None else np.stack(twists),
        cameras=tuple(obs.cameras),
    )


def _flat_images(
    images: list[NDArray[_Pixel]],
) -> tuple[NDArray[_Pixel], NDArray[np.int64], NDArray[np.int64]]:
    """One flat buffer of (H, W) images (their dtype kept), offsets and (W, H) per image."""
    offs, wh, acc = [], [], 0
    for g in images:
        offs.append(acc)
        wh.append((g.shape[1], g.shape[0]))
        acc += g.size
    flat = np.ascontiguousarray(np.concatenate([g.reshape(-1) for g in images]))
    return flat, np.asarray(offs, dtype=np.int64), np.asarray(wh, dtype=np.int64)


def local_contrast(grey: F32, sigma_px: float) -> F32:
    """(H, W) grey image -> its local contrast mapped into [0, 1].

    ``c = (g - G*g) / (sqrt(G*(g - G*g)^2) + 0.02)`` with ``G`` a Gaussian of ``sigma_px``,
    then the 1st..99th percentiles stretched onto [0, 1]. Why: on street scenes the plain
    reflectivity-grey histogram is dominated by *regions* (road against facades and
    vegetation), whose grey level drifts smoothly over the image and whose reflectivity
    drifts with range and incidence; that dependence barely changes when the cloud slides
    over the image, and on KITTI it even grows when the ground is tilted and shifted away
    from the truth (4 deg / 55 cm). Removing the local mean leaves the texture — lane
    markings, signs, shadows, object borders — which only matches at the right pose; the
    division by the local spread keeps faint texture in dark or flat regions from drowning.
    """
    g = np.ascontiguousarray(grey, dtype=np.float32)
    d = g - cv2.GaussianBlur(g, (0, 0), sigma_px)
    sd = np.sqrt(np.maximum(cv2.GaussianBlur(d * d, (0, 0), sigma_px), 0.0))
    c = d / (sd + np.float32(0.02))
    lo, hi = (float(v) for v in np.percentile(c, [1.0, 99.0]))
    if not hi - lo > 1e-3:  # a flat image: rounding noise only, nothing to stretch
        return np.zeros_like(g)
    return np.ascontiguousarray(np.clip((c - lo) / (hi - lo), 0.0, 1.0), dtype=np.float32)


def visibility_mask(
    pairs: PreparedPairs, T_rig_lidar: F64, cell_px: int = 6, depth_tol: float = 0.25
) -> NDArray[np.bool_]:
    """(N,) True for points not hidden behind a nearer point of the same pair.

    A z-buffer at ``cell_px`` resolution: a point is hidden when the nearest point in its
    cell is more than ``depth_tol`` (relative) nearer. Lidar and camera do not share a
    viewpoint, so without this test points seen by the lidar behind a foreground object vote
    with the object's grey level.
    """
    keep = np.ones(pairs.P.shape[0], dtype=bool)
    Tk = pairs.pair_transforms(T_rig_lidar)[0].astype(np.float64)
    for k in range(pairs.n_pairs):
        a, b = pairs.starts[k], pairs.starts[k + 1]
        if b == a:
            continue
        T = np.eye(4)
        T[:3] = Tk[k]
        Pc = se3.transform_points(T, pairs.P[a:b].astype(np.float64))
        fx, fy, cx, cy = (float(v) for v in pairs.intr[k])
        H, W = pairs.grey[k].shape
        z = Pc[:, 2]
        front = z > float(pk.ZMIN)
        zs = np.where(front, z, 1.0)
        u = fx * Pc[:, 0] / zs + cx
        v = fy * Pc[:, 1] / zs + cy
        inside = front & (u >= 0) & (u < W) & (v >= 0) & (v < H)
        cw = W // cell_px + 1
        cell = (v.clip(0, H - 1) // cell_px).astype(np.int64) * cw + (
            u.clip(0, W - 1) // cell_px
        ).astype(np.int64)
        zbuf = np.full(cw * (H // cell_px + 1), np.inf)
        np.minimum.at(zbuf, cell[inside], z[inside])
        hidden = inside & (z > zbuf[cell] * (1.0 + depth_tol) + 0.1)
        keep[a:b] = ~hidden
    return keep


def _histogram_image(grey: F32, contrast_px: float, blur_px: float, bins: int,
                     cache: PrepCache | None = None) -> NDArray[np.uint16]:
    """A grey image as the histogram kernel samples it: local contrast, blur, fixed point.

    The local contrast does not depend on the blur, so ``cache`` keeps it for the other
    coarse-to-fine levels (it is most of the image's preparation)."""
    g = (cached(cache, "local contrast", (grey,), (contrast_px,),
                partial(local_contrast, grey, contrast_px)) if contrast_px > 0 else grey)
    if blur_px > 0:
        g = cv2.GaussianBlur(g, (0, 0), blur_px)
    return pk.quantise_image(g, bins)


def _edge_magnitude(grey: F32) -> F32:
    """Sobel gradient magnitude normalised to its 99th percentile, at most 1."""
    gb = cv2.GaussianBlur(grey, (0, 0), 1.0)
    gx = cv2.Sobel(gb, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(gb, cv2.CV_32F, 0, 1, ksize=3)
    e = np.sqrt(gx * gx + gy * gy)
    e /= max(float(np.percentile(e, 99.0)), 1e-6)
    return np.ascontiguousarray(np.minimum(e, 1.0), dtype=np.float32)


def _edge_image(grey: F32, blur_px: float, cache: PrepCache | None = None) -> F32:
    """:func:`_edge_magnitude` blurred, max 1 (``cache`` keeps the magnitude, which does
    not depend on the blur, for the other coarse-to-fine levels; it is not changed)."""
    e = cached(cache, "edge magnitude", (grey,), (), partial(_edge_magnitude, grey))
    if blur_px > 0:
        e = cv2.GaussianBlur(e, (0, 0), blur_px)
        e /= max(float(e.max()), 1e-6)
    return np.ascontiguousarray(e, dtype=np.float32)


class HistogramCost:
    """MI, χ² or NID of the aggregated reflectivity x grey joint histogram.

    Args:
        pairs: prepared pairs (:func:`prepare_pairs`).
        statistic: ``"mi"``, ``"chi2"`` or ``"nid"`` (scored as 1 - NID, to maximise).
        bins: histogram bins per axis (at most 256: bins are uint8).
        smoothing: Gaussian KDE smoothing with Silverman bandwidth (Pandey's Σ^½ rule).
        soft: split each vote between the two nearest grey bins (smoother in the pose).
        blur_px: Gaussian blur of the images (coarse-to-fine stages use more).
        use_numba: the fused kernels (True) or the plain numpy reference (False).
        mask: (N,) points that may vote (e.g. :func:`visibility_mask`), or None for all.
        contrast_px: when > 0, the grey image is replaced by its :func:`local_contrast` at
            this scale (pixels) before the blur; 0 keeps Pandey's plain grey level.
        cache: keeps each image's preparation for costs built on subsets of these pairs.

    Data that do not depend on the candidate are laid out once here for the kernel: points
    as float32 x, y, z rows, the reflectivity bin of each point, and the images as uint16
    fixed point in grey-bin units (see :mod:`camlidar.costs.projection_kernel`).
    """

    def __init__(
        self,
        pairs: PreparedPairs,
        statistic: str = "mi",
        bins: int = 64,
        smoothing: bool = True,
        soft: bool = True,
        blur_px: float = 0.0,
        use_numba: bool = True,
        mask: NDArray[np.bool_] | None = None,
        contrast_px: float = 0.0,
        cache: PrepCache | None = None,
    ) -> None:
        if not 2 <= bins <= 256:
            raise InputFormatError(f"bins: expected 2..256, got {bins}")
        finite = np.isfinite(pairs.intensity)
        if not np.any(finite):
            raise InsufficientDataError(
                "the clouds carry no reflectivity, which MI/chi2/NID need; "
                "use the 'edge' method (depth discontinuities against image edges) instead"
            )
        self.pairs = pairs
        self.statistic = statistic
        self.bins = bins
        self.smoothing = smoothing
        self.soft = soft
        self.use_numba = use_numba
        inten = np.where(finite, pairs.intensity, 0.0)
        hi = float(np.percentile(inten[finite], 99.5))
        lo = float(np.min(inten[finite]))
        scale = bins / (hi - lo) if hi > lo else 0.0
        xb = np.clip(((inten - lo) * scale).astype(np.int64), 0, bins - 1).astype(np.uint8)
        keep = finite if mask is None else finite & mask
        # Non-finite coordinates never vote (the numpy version drops them by comparison);
        # the kernel's fast-math flags assume finite values, so they go here.
        keep = keep & np.all(np.isfinite(pairs.P), axis=1)
        # Filtered points are compacted away so the kernel never sees them.
        idx = np.flatnonzero(keep)
        if idx.size >= pk.MAX_VOTES:
            raise InputFormatError(
                f"{idx.size} points: a histogram cost takes fewer than {pk.MAX_VOTES}; "
                "use fewer frames or subsample the clouds"
            )
        self._idx = idx  # the voting points' indices into pairs.P
        self._P3 = np.ascontiguousarray(pairs.P[idx].T)  # (3, n) x, y, z rows
        self._xbin = np.ascontiguousarray(xb[idx])
        pair_of = np.searchsorted(pairs.starts, idx, side="right") - 1
        counts = np.bincount(pair_of, minlength=pairs.n_pairs)
        self._starts = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        imgs = [cached(cache, "histogram image", (g,), (contrast_px, blur_px, bins),
                       partial(_histogram_image, g, contrast_px, blur_px, bins, cache))
                for g in pairs.grey]
        self._imgs = imgs
        self._flat, self._off, self._wh = _flat_images(imgs)
        self._bandwidth: tuple[float, float] | None = None
        self._weights: tuple[F64, F64] | None = None
        # Fewest votes a candidate needs for a score (else -inf): a statistic of a handful of
        # votes is noise that can outscore the truth. Callers may raise it.
        self.min_votes = 10

    @property
    def n_points(self) -> int:
        """Points that can vote (after the reflectivity and visibility filters)."""
        return int(self._P3.shape[1])

    def with_clock_offset(self, offset_s: float) -> HistogramCost:
        """This cost with the images ``offset_s`` seconds later on the lidar's clock
        (:meth:`PreparedPairs.with_clock_offset`). It shares the laid-out points and
        images, ``min_votes`` and the smoothing bandwidth, which must already be fixed (one
        call first), so that scores at different offsets compare."""
        if self.smoothing and self._bandwidth is None:
            raise CalibrationError("with_clock_offset: evaluate the cost once first (the "
                                   "smoothing bandwidth is fixed by its first histogram)")
        out = copy.copy(self)
        out.pairs = self.pairs.with_clock_offset(offset_s)
        return out

    def with_rolling_shutter(self, readout_s: float, T_rig_lidar: F64) -> HistogramCost:
        """This cost with each point at its image row's time for a ``readout_s`` readout,
        the rows where ``T_rig_lidar`` (and any clock offset: apply that first) projects
        the points (:meth:`PreparedPairs.with_rolling_shutter`). It shares the images, bins,
        ``min_votes`` and the smoothing bandwidth, which must already be fixed, so that
        scores at different readouts compare; the same points vote (the reflectivity and
        visibility filters are kept, not taken again). Readouts below 0 are allowed here
        (rows read bottom to top, for a derivative at 0)."""
        if self.smoothing and self._bandwidth is None:
            raise CalibrationError("with_rolling_shutter: evaluate the cost once first (the "
                                   "smoothing bandwidth is fixed by its first histogram)")
        out = copy.copy(self)
        out.pairs = self.pairs.with_rolling_shutter(readout_s, T_rig_lidar)
        out._P3 = np.ascontiguousarray(out.pairs.P[self._idx].T)
        return out

    def histograms(self, T_rig_lidar: F64) -> F64:
        """(M, bins, bins) raw joint histograms of (M, 4, 4) candidates (counts)."""
        T = self.pairs.pair_transforms(T_rig_lidar)
        M = T.shape[0]
        hist = np.zeros((M, self.bins, self.bins), dtype=np.float64)
        if self.use_numba:
            pk.scan_histogram_kernel(
                self._P3,
                self._xbin,
                self._starts,
                T,
                self.pairs.intr,
                self._flat,
                self._off,
                self._wh,
                self.soft,
                hist,
            )
            return hist
        P = self._P3.T
        for m in range(M):
            for k in range(self.pairs.n_pairs):
                a, b = self._starts[k], self._starts[k + 1]
                hist[m] += joint_histogram_numpy(
                    P[a:b],
                    self._xbin[a:b],
                    T[m, k],
                    self.pairs.intr[k],
                    self._imgs[k],
                    self.bins,
                    self.bins,
                    self.soft,
                )
        return hist

    def pdfs(self, T_rig_lidar: F64) -> tuple[F64, F64]:
        """((M, bins, bins) joint pdfs, (M,) votes) of (M, 4, 4) candidates: the histograms
        smoothed as the statistic sees them and normalised (the CRLB's model)."""
        h = self.histograms(T_rig_lidar)
        votes = h.sum(axis=(1, 2))
        hs = self.smoothed(h)
        tot = hs.sum(axis=(1, 2), keepdims=True)
        return hs / np.where(tot > 0, tot, 1.0), votes

    def _fix_bandwidth(self, hist: F64) -> tuple[float, float]:
        if self._bandwidth is None:
            self._bandwidth = silverman_bandwidth(hist.reshape(-1, self.bins, self.bins)[0])
        return self._bandwidth

    def smoothed(self, hist: F64) -> F64:
        """Histograms after the KDE smoothing (bandwidth fixed at the first call)."""
        if not self.smoothing:
            return hist
        return smooth_histogram(hist, self._fix_bandwidth(hist))

    def __call__(self, T_rig_lidar: F64) -> F64:
        """(M,) scores (to maximise) of (M, 4, 4) candidates; -inf under ``min_votes``."""
        hist = self.histograms(T_rig_lidar)
        if self.use_numba and self.statistic in STATISTICS:
            if self._weights is None:
                if self.smoothing:
                    bx, by = self._fix_bandwidth(hist)
                    self._weights = (gaussian_kernel_weights(bx), gaussian_kernel_weights(by))
                else:
                    self._weights = (np.ones(1), np.ones(1))
            s = np.empty(hist.shape[0])
            n = np.empty(hist.shape[0])
            pk.statistic_kernel(
                hist, *self._weights, pk.STATISTIC_CODES[self.statistic], s, n
            )
        else:
            s = score(self.smoothed(hist), self.statistic)
            n = hist.sum(axis=(1, 2))
        return np.where(n >= self.min_votes, s, -np.inf)

    def point_votes(
        self, T_rig_lidar: F64, block_px: float = 32.0
    ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
        """Each vote of one candidate: (n_vote,) reflectivity bin, nearest grey bin, block id.

        The block id numbers ``block_px`` x ``block_px`` image tiles of each pair: votes in
        one tile see overlapping, correlated pixels, which a covariance must not treat as
        independent (see :func:`camlidar.optim.crlb.block_inflation`).
        """
        T = self.pairs.pair_transforms(np.asarray(T_rig_lidar).reshape(1, 4, 4))[0]
        P = self._P3.T
        xs, ys, blocks = [], [], []
        base = 0
        for k in range(self.pairs.n_pairs):
            a, b = self._starts[k], self._starts[k + 1]
            H, W = self._imgs[k].shape
            ok, u, v, g = fixed_point_samples(P[a:b], T[k], self.pairs.intr[k], self._imgs[k])
            xs.append(self._xbin[a:b][ok].astype(np.int64))
            ys.append(nearest_bin(g, self.bins))
            cw = int(W // block_px) + 1
            tile = (v // block_px).astype(np.int64) * cw + (u // block_px).astype(np.int64)
            blocks.append(base + tile)
            base += cw * (int(H // block_px) + 1)
        return np.concatenate(xs), np.concatenate(ys), np.concatenate(blocks)

    def votes(self, T_rig_lidar: F64) -> float:
        """Number of votes (points projected into an image) of one candidate."""
        return float(self.histograms(np.asarray(T_rig_lidar).reshape(1, 4, 4)).sum())


class EdgeCost:
    """Edge alignment: image gradient magnitude at lidar range discontinuities (Levinson).

    Score = Σ_i w_i E(u_i) / Σ_i w_i over all weighted points (a constant denominator, so
    pushing points out of the image does not pay). ``E`` is the Sobel gradient magnitude of
    the grey image, normalised per image, blurred by ``blur_px`` (coarse-to-fine widens the
    basin) and renormalised to a maximum of 1.
    """

    def __init__(
        self,
        pairs: PreparedPairs,
        blur_px: float = 2.0,
        use_numba: bool = True,
        mask: NDArray[np.bool_] | None = None,
        cache: PrepCache | None = None,
    ) -> None:
        self.pairs = pairs
        self.use_numba = use_numba
        self.blur_px = blur_px
        w = pairs.weight if mask is None else np.where(mask, pairs.weight, np.float32(0))
        idx = np.flatnonzero(w > 0)
        if idx.size < 50:
            raise InsufficientDataError(
                f"only {idx.size} lidar points on range discontinuities near the images: "
                "the edge cost needs scenes with depth edges (poles, cars, building corners)"
            )
        self._P = np.ascontiguousarray(pairs.P[idx])
        # by coordinate for the kernel, whose projection then vectorises
        self._P3 = np.ascontiguousarray(self._P.T)
        self._w = np.ascontiguousarray(w[idx], dtype=np.float32)
        pair_of = np.searchsorted(pairs.starts, idx, side="right") - 1
        counts = np.bincount(pair_of, minlength=pairs.n_pairs)
        self._starts = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self._total = float(np.sum(self._w, dtype=np.float64))
        imgs = [cached(cache, "edge image", (g,), (blur_px,),
                       partial(_edge_image, g, blur_px, cache))
                for g in pairs.grey]
        self._imgs = imgs
        self._flat, self._off, self._wh = _flat_images(imgs)

    @property
    def n_points(self) -> int:
        """Weighted (edge) points."""
        return int(self._P.shape[0])

    def __call__(self, T_rig_lidar: F64) -> F64:
        """(M,) scores of (M, 4, 4) candidates."""
        T = self.pairs.pair_transforms(T_rig_lidar)
        M = T.shape[0]
        out = np.zeros((M, 2), dtype=np.float64)
        if self.use_numba:
            pk.edge_kernel(
                self._P3,
                self._w,
                self._starts,
                T,
                self.pairs.intr,
                self._flat,
                self._off,
                self._wh,
                out,
            )
        else:
            for m in range(M):
                for k in range(self.pairs.n_pairs):
                    a, b = self._starts[k], self._starts[k + 1]
                    s, n = edge_sums_numpy(
                        self._P[a:b], self._w[a:b], T[m, k], self.pairs.intr[k], self._imgs[k]
                    )
                    out[m, 0] += s
                    out[m, 1] += n
        return out[:, 0] / self._total
