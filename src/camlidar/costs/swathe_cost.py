"""NID / MI of push-broom swathes against camera images (seed 001 eq. 8–9).

For camera ``p`` the cost of a candidate ``T_cam_lrf`` is the mean over that camera's selected
images of the NID (or MI) between the LRF intensity of the swathe points and the grey level
at their projections. Each image ``s`` has its own swathe: the scans swept while the vehicle
drove over what the image shows, registered into the base frame at the image time
(:func:`camlidar.data.swathe.prepare_swathe`), so a candidate only re-evaluates
``SwatheGeometry.points`` and then projects with the fixed ``T_cam_base``. Which beams an
image uses is decided once, at the reference extrinsic: inside the image by a margin, seen by
the camera (:func:`visible_points`), on a surface whose angle of incidence is known (the
intensity is corrected for it) — see :func:`build_swathe_cost`.

This module is a thin adapter around the kernels of the scan–image cost
(:mod:`camlidar.costs.projection_kernel`): a compiled loop re-registers the swathe for the
candidate into float32 x, y, z rows (:func:`swathe_points_f32`, the same float64 arithmetic
as :meth:`SwatheGeometry.points`), :func:`~camlidar.costs.projection_kernel.scan_histogram_kernel`
projects, samples and votes (one call per image, exact packed votes, images uint16 fixed
point in grey-bin units), and :func:`~camlidar.costs.projection_kernel.statistic_kernel`
smooths each image's histogram with its own fixed bandwidth and scores it — the definitions of
:mod:`camlidar.costs.statistics`, to rounding. :class:`SwatheCostData` is plain arrays so
that it pickles to process pools and Dask workers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numba
import numpy as np
from numpy.typing import NDArray

from camlidar.costs import projection_kernel as pk
from camlidar.costs.statistics import gaussian_kernel_weights, silverman_bandwidth
from camlidar.data.pushbroom import PushbroomObservations
from camlidar.data.sensors import Image
from camlidar.data.swathe import (
    SwatheGeometry,
    incidence_cosines,
    prepare_swathe,
    swathe_window,
)
from camlidar.errors import InputFormatError, InsufficientDataError
from camlidar.geometry import se3
from camlidar.geometry.camera import PinholeCamera

__all__ = [
    "SwatheCostData",
    "build_swathe_cost",
    "swathe_histograms",
    "swathe_image_statistics",
    "swathe_objective",
    "swathe_points_f32",
    "swathe_statistics",
    "visible_points",
]

F64 = NDArray[np.float64]
F32 = NDArray[np.float32]


@dataclass(frozen=True, eq=False)
class SwatheCostData:
    """Everything one camera's cost needs, as plain arrays.

    Attributes:
        camera: the camera's frame name.
        geometry: the swathes of all selected images concatenated (``points`` gives (N, 3)
            points in the base frame at each beam's image time).
        starts: (n_images + 1,) point offsets of the images in ``geometry``.
        xbin: (N,) uint8 intensity bin of each beam.
        T_cam_base: (4, 4) the camera's known mounting.
        intr: (1, 4) float32 fx, fy, cx, cy.
        images: flat uint16 fixed-point grey images
            (:func:`~camlidar.costs.projection_kernel.quantise_image` with ``bins``, the
            layout of :func:`~camlidar.costs.projection_kernel.scan_histogram_kernel`),
            ``img_off`` (n_images,) offsets into it, ``img_wh`` (1, 2) width and height.
        bandwidth: (n_images, 2) KDE bandwidth (bins) per image, fixed at the reference extrinsic
            so every candidate is smoothed alike and the cost is deterministic.
        bins: histogram bins per axis.
        stamps: (n_images,) image times.
        centroid_cam: (3,) mean of the points in the camera frame at the reference extrinsic
            (the pivot that decouples rotation from translation in a search).
        multiplicity: mean number of the cost's images each beam votes in (consecutive
            images share most of their swathe, so their evidence is not independent).
    """

    camera: str
    geometry: SwatheGeometry
    starts: NDArray[np.int64]
    xbin: NDArray[np.uint8]
    T_cam_base: F64
    intr: F32
    images: NDArray[np.uint16]
    img_off: NDArray[np.int64]
    img_wh: NDArray[np.int64]
    bandwidth: F64
    bins: int
    stamps: F64
    centroid_cam: F64
    multiplicity: float = 1.0

    @property
    def n_images(self) -> int:
        """Images in the cost."""
        return int(self.starts.size - 1)

    def kernel_weights(self) -> list[tuple[F64, F64]]:
        """Per image, the 1-D Gaussian weights of its bandwidth (intensity, grey) as
        :func:`~camlidar.costs.projection_kernel.statistic_kernel` takes them; computed once."""
        w = self.__dict__.get("_weights")
        if w is None:
            w = [(gaussian_kernel_weights(float(bx)), gaussian_kernel_weights(float(by)))
                 for bx, by in self.bandwidth]
            object.__setattr__(self, "_weights", w)
        return list(w)


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _points_kernel(P_lrf: F64, rows: F64, T: F64, out: F32) -> None:
    """Beams (N, 3) through ``T`` (4, 4) and their own poses ``rows`` (3, 4, N) into ``out``
    (3, N) float32; the float64 operations of :meth:`SwatheGeometry.points`, in its order."""
    for n in range(P_lrf.shape[0]):
        x = P_lrf[n, 0]
        y = P_lrf[n, 1]
        q0 = T[0, 0] * x + T[0, 1] * y + T[0, 3]
        q1 = T[1, 0] * x + T[1, 1] * y + T[1, 3]
        q2 = T[2, 0] * x + T[2, 1] * y + T[2, 3]
        for i in range(3):
            out[i, n] = np.float32(rows[i, 0, n] * q0 + rows[i, 1, n] * q1
                                   + rows[i, 2, n] * q2 + rows[i, 3, n])


def swathe_points_f32(geometry: SwatheGeometry, T_base_lrf: F64) -> F32:
    """(3, N) float32 x, y, z rows of ``geometry.points(T_base_lrf)`` (4, 4), compiled.

    The same float64 arithmetic as :meth:`SwatheGeometry.points`, rounded to float32 once at
    the end, so the two agree bit for bit after the cast.
    """
    T = np.ascontiguousarray(T_base_lrf, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise InputFormatError(f"T_base_lrf: expected a finite (4, 4) transform, got {T.shape}")
    out = np.empty((3, len(geometry)), dtype=np.float32)
    _points_kernel(np.ascontiguousarray(geometry.P_lrf), geometry.rows_ref_base, T, out)
    return out


def _pinhole_grey(cam: object, grey: F32) -> tuple[F32, F64]:
    if not isinstance(cam, PinholeCamera):
        raise InputFormatError(
            f"camera {getattr(cam, 'frame', '?')}: the push-broom cost supports pinhole cameras"
        )
    K = np.asarray(cam.K, dtype=np.float64)
    if np.any(cam.dist != 0):
        grey = cv2.undistort(grey, K, np.asarray(cam.dist, dtype=np.float64), None, K)
    return np.ascontiguousarray(grey, dtype=np.float32), K


def visible_points(uv: F64, z: F64, width: int, height: int, cell_px: float,
                   rel: float = 0.1, abs_m: float = 0.25) -> NDArray[np.bool_]:
    """(N,) True for points not hidden behind other points of the same swathe.

    A z-buffer of the points themselves: the image is cut into ``cell_px`` cells, each
    keeps its nearest depth, widened by one cell left and right (thin upright occluders
    such as poles hold few points), and a point more than ``rel`` x that depth + ``abs_m``
    behind it is hidden. The LRF sweeps a scene from behind and beside where the camera
    saw it from, so it measures surfaces the camera could not see (the pavement behind a
    parked car, the back of a pole); their intensities would be compared with the grey of
    the occluder. Cells are small vertically so that the depth change along the ground
    within a cell stays below the threshold.

    Args:
        uv: (N, 2) pixel coordinates; z: (N,) depths in the camera frame, metres.
        width, height: image size in pixels.
    """
    gw = math.ceil(width / cell_px) + 1
    gh = math.ceil(height / cell_px) + 1
    cu = np.clip((uv[:, 0] / cell_px).astype(np.int64), 0, gw - 1)
    cv_ = np.clip((uv[:, 1] / cell_px).astype(np.int64), 0, gh - 1)
    zbuf = np.full((gh, gw), np.inf)
    np.minimum.at(zbuf, (cv_, cu), z)
    wide = zbuf.copy()
    wide[:, 1:] = np.minimum(wide[:, 1:], zbuf[:, :-1])
    wide[:, :-1] = np.minimum(wide[:, :-1], zbuf[:, 1:])
    out: NDArray[np.bool_] = z <= wide[cv_, cu] * (1.0 + rel) + abs_m
    return out


def build_swathe_cost(
    obs: PushbroomObservations,
    camera: int,
    T_cam_lrf_ref: F64,
    distance_range: tuple[float, float] = (1.5, 12.0),
    image_stride: int = 1,
    max_images: int = 8,
    bins: int = 32,
    blur_px: float = 1.0,
    border_deg: float = 3.0,
    max_points_per_image: int = 20000,
    intensity_correction: str = "incidence",
    min_cos: float = 0.2,
    visibility: bool = True,
) -> SwatheCostData:
    """Prepare camera ``camera``'s cost: image selection, swathes, bins, smoothing bandwidth.

    Args:
        obs: the observations.
        camera: rig index of the camera.
        T_cam_lrf_ref: (4, 4) reference extrinsic; only beams that project at least
            ``border_deg`` inside the image border under it are kept.
        distance_range: metres of path driven after an image during which the scans are
            swept into its swathe (:func:`camlidar.data.swathe.swathe_window`).
        image_stride: use every ``image_stride``-th image of each drive.
        max_images: at most this many images, spread evenly over those that have a swathe.
        bins: histogram bins per axis.
        blur_px: Gaussian blur of the images (widens the basin).
        border_deg: inner margin of the image, degrees. The point set of each image is
            fixed here: a point that crossed the border during the search would add or drop
            a vote, and those steps (~1e-4 in NID each) are as large as the cost's curvature
            along its weakest direction; with the margin no point leaves the image for
            extrinsic errors below about ``border_deg``.
        max_points_per_image: beams kept per image (evenly subsampled, deterministic).
        intensity_correction: ``"incidence"`` divides every intensity by the cosine of its
            angle of incidence (:func:`camlidar.data.swathe.incidence_cosines`, at the
            reference extrinsic) and drops beams without a plane to measure it on or hitting
            at more than ``arccos(min_cos)``; ``"none"`` uses the raw intensities. Raw
            intensities bias the optimum: the side beams see the road darker than the
            central ones, which the images do not, and the search trades that off against
            alignment (measured: several tenths of a degree of roll and yaw, and a slide
            along the pitch / along-track valley).
        visibility: drop the points the camera cannot see (:func:`visible_points`, at the
            reference extrinsic).

    Raises:
        InsufficientDataError: no image has swathe points inside it.
    """
    cam = obs.cameras[camera]
    T_cb = np.asarray(obs.T_cam_base[camera], dtype=np.float64)
    T_bl_ref = se3.inverse(T_cb) @ se3.validate_transform(T_cam_lrf_ref, "T_cam_lrf")
    tan_m = -math.tan(math.radians(border_deg))
    if intensity_correction not in ("incidence", "none"):
        raise InputFormatError(
            f"intensity_correction: 'incidence' or 'none', got {intensity_correction!r}"
        )
    Pick = tuple[SwatheGeometry, NDArray[np.bool_], F32, float, F64, int]
    # Candidates: images whose swathe window holds beams; (drive, image, scan window).
    cands: list[tuple[int, Image, NDArray[np.bool_]]] = []
    drive_data: dict[int, tuple[SwatheGeometry, NDArray[np.int64], list[F64] | None]] = {}
    for di, d in enumerate(obs.drives):
        traj = d.trajectory
        # The whole drive's swathe in the world, interpolated once; each image's swathe is
        # then a selection of its beams re-referenced to the image's base pose.
        # Scans the trajectory does not cover are never in a window (swathe_window).
        lo, hi = float(traj.stamps[0]), float(traj.stamps[-1])
        covered = np.array([
            lo <= float(np.min(sc.point_times if sc.point_times is not None else sc.stamp))
            and float(np.max(sc.point_times if sc.point_times is not None else sc.stamp)) <= hi
            for sc in d.scans])
        if not covered.any():
            continue
        k_cov = np.flatnonzero(covered)
        world = prepare_swathe([d.scans[k] for k in k_cov], traj, lo, T_world_ref=np.eye(4))
        scan_of = k_cov[world.scan_index]  # index into d.scans of every beam
        cos_scan: list[F64] | None = None
        if intensity_correction == "incidence":
            cos_scan = [np.full(len(sc.angles), np.nan) for sc in d.scans]
            for k, c in zip(k_cov, incidence_cosines([d.scans[k] for k in k_cov], traj,
                                                     T_bl_ref), strict=True):
                cos_scan[k] = c
        drive_data[di] = (world, scan_of, cos_scan)
        for im in d.images[camera][:: max(int(image_stride), 1)]:
            t = float(im.stamp)
            if not traj.stamps[0] <= t <= traj.stamps[-1]:
                continue
            try:
                idx = swathe_window(d.scans, traj, t, distance_range=distance_range)
            except InsufficientDataError:
                continue
            win = np.zeros(len(d.scans), dtype=bool)
            win[idx] = True
            win &= covered
            if win[scan_of].any():
                cands.append((di, im, win))
    if not isinstance(cam, PinholeCamera):
        raise InputFormatError(f"camera {cam.frame}: the push-broom cost supports pinhole cameras")
    fx, fy, cx, cy = cam.K[0, 0], cam.K[1, 1], cam.K[0, 2], cam.K[1, 2]

    def evaluate(di: int, im: Image, win: NDArray[np.bool_]) -> Pick | None:
        """The image's beams that vote, or None when fewer than 200 do."""
        d = obs.drives[di]
        traj = d.trajectory
        world, scan_of, cos_scan = drive_data[di]
        t = float(im.stamp)
        in_win = win[scan_of]
        A = se3.inverse(traj.interpolate(t))
        rw = world.rows_ref_base[:, :, in_win]
        rows_img = np.empty_like(rw)
        for i in range(3):
            rows_img[i] = A[i, 0] * rw[0] + A[i, 1] * rw[1] + A[i, 2] * rw[2]
            rows_img[i, 3] += A[i, 3]
        inten_w = world.intensity[in_win] if world.intensity is not None else None
        geo = SwatheGeometry(world.P_lrf[in_win], world.time[in_win], inten_w,
                             scan_of[in_win], np.zeros((0, 4, 4)),
                             np.zeros(int(in_win.sum()), dtype=np.int64),
                             np.ascontiguousarray(rows_img), t, traj.body)
        if geo.intensity is None:
            raise InsufficientDataError(
                "push-broom scans carry no intensities, which NID/MI need"
            )
        if cos_scan is None:
            inten_k = geo.intensity
        else:
            cos = np.concatenate([cos_scan[i][d.scans[i].valid] for i in np.flatnonzero(win)])
            with np.errstate(invalid="ignore", divide="ignore"):
                inten_k = np.where(cos >= min_cos, geo.intensity / cos, np.nan)
        grey, _ = _pinhole_grey(cam, im.grey())
        Pc = se3.transform_points(T_cb, geo.points(T_bl_ref))
        z = Pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            xn, yn = Pc[:, 0] / z, Pc[:, 1] / z
        keep = (z > 0.5) & (xn > -cx / fx - tan_m) & (xn < (cam.width - cx) / fx + tan_m)
        keep &= (yn > -cy / fy - tan_m) & (yn < (cam.height - cy) / fy + tan_m)
        keep &= np.isfinite(inten_k)
        if visibility:
            sel = np.flatnonzero(keep)
            uv = np.stack([fx * xn[sel] + cx, fy * yn[sel] + cy], axis=1)
            cell = max(2.0, cam.width / 160.0)
            keep[sel[~visible_points(uv, z[sel], cam.width, cam.height, cell)]] = False
        if int(keep.sum()) < 200:
            return None
        sel = np.flatnonzero(keep)
        if sel.size > max_points_per_image:
            sel = sel[np.linspace(0, sel.size - 1, max_points_per_image).astype(np.int64)]
        mask = np.zeros(len(geo), dtype=bool)
        mask[sel] = True
        return geo, mask, grey, t, inten_k, di

    def spread(n: int) -> list[int]:
        """At most ``max_images`` of ``n`` indices, spread evenly."""
        if n <= max_images:
            return list(range(n))
        return [int(i) for i in np.unique(np.linspace(0, n - 1, max_images).round())]

    # The images are spread evenly over those with at least 200 voting beams. Most
    # candidates have them, so only the spread of the candidates is prepared; should one
    # of those fall short, every candidate is, and the spread is taken over the good ones.
    done: dict[int, Pick | None] = {}
    for i in spread(len(cands)):
        done[i] = evaluate(*cands[i])
    if any(v is None for v in done.values()):
        for i in range(len(cands)):
            if i not in done:
                done[i] = evaluate(*cands[i])
    good = [v for _, v in sorted(done.items()) if v is not None]
    if not good:
        raise InsufficientDataError(
            f"camera {cam.frame}: no image has swathe points in view at the initial extrinsic; "
            "check the initial guess, the trajectory and that the drive is long enough for "
            "the LRF to sweep what the camera saw"
        )
    picks = [good[i] for i in spread(len(good))]
    P_l, rows, inten, starts, greys, stamps, beam_ids = [], [], [], [0], [], [], []
    for geo, mask, grey, t, inten_k, di in picks:
        # A beam is one (drive, firing time): the same beam in several images counts once.
        beam_ids.append(np.stack([np.full(int(mask.sum()), float(di)), geo.time[mask]], axis=1))
        P_l.append(geo.P_lrf[mask])
        rows.append(geo.rows_ref_base[:, :, mask])
        inten.append(inten_k[mask])
        starts.append(starts[-1] + int(mask.sum()))
        greys.append(grey)
        stamps.append(t)
    P_all = np.concatenate(P_l)
    n = P_all.shape[0]
    geometry = SwatheGeometry(
        P_all, np.zeros(n), None, np.zeros(n, dtype=np.int64), np.zeros((0, 4, 4)),
        np.zeros(n, dtype=np.int64), np.ascontiguousarray(np.concatenate(rows, axis=2)),
        float(stamps[0]), "base@image",
    )
    it = np.concatenate(inten)
    lo, hi = float(np.min(it)), float(np.percentile(it, 99.5))
    if not hi > lo:
        raise InsufficientDataError("push-broom intensities are constant: NID/MI have no signal")
    xbin = np.clip(((it - lo) * (bins / (hi - lo))).astype(np.int64), 0, bins - 1)
    imgs = []
    for g in greys:
        if blur_px > 0:
            g = cv2.GaussianBlur(g, (0, 0), float(blur_px))
        imgs.append(pk.quantise_image(g, bins).reshape(-1))
    off = np.concatenate([[0], np.cumsum([g.size for g in imgs[:-1]])]).astype(np.int64)
    data = SwatheCostData(
        camera=cam.frame,
        geometry=geometry,
        starts=np.asarray(starts, dtype=np.int64),
        xbin=xbin.astype(np.uint8),
        T_cam_base=T_cb,
        intr=np.array([[fx, fy, cx, cy]], dtype=np.float32),
        images=np.ascontiguousarray(np.concatenate(imgs)),
        img_off=off,
        img_wh=np.array([[cam.width, cam.height]], dtype=np.int64),
        bandwidth=np.zeros((len(picks), 2)),
        bins=int(bins),
        stamps=np.asarray(stamps),
        centroid_cam=se3.transform_points(T_cb, geometry.points(T_bl_ref)).mean(axis=0),
        multiplicity=float(n / len(np.unique(np.concatenate(beam_ids), axis=0))),
    )
    h = swathe_histograms(data, T_cam_lrf_ref)
    bw = np.array([silverman_bandwidth(hk) for hk in h])
    object.__setattr__(data, "bandwidth", bw)
    return data


def swathe_histograms(data: SwatheCostData, T_cam_lrf: F64) -> F64:
    """(n_images, bins, bins) raw joint histograms (intensity x grey) of one candidate (4, 4)."""
    T_bl = se3.inverse(data.T_cam_base) @ np.asarray(T_cam_lrf, dtype=np.float64)
    P3 = swathe_points_f32(data.geometry, T_bl)
    T = np.ascontiguousarray(data.T_cam_base[None, None, :3, :], dtype=np.float32)
    out = np.zeros((data.n_images, data.bins, data.bins))
    for k in range(data.n_images):
        pk.scan_histogram_kernel(
            P3, data.xbin, data.starts[k : k + 2], T, data.intr, data.images,
            data.img_off[k : k + 1], data.img_wh, True, out[k : k + 1],
        )
    return out


def _per_image(data: SwatheCostData, h: F64, statistic: str) -> F64:
    """(n_images,) NID or MI of each image's histogram ``h`` (n_images, bins, bins), each
    smoothed with its own bandwidth; an image with fewer than 50 votes counts with NID 1 and
    MI 0 (no evidence), so moving the swathe out of view never pays."""
    s = np.full(data.n_images, np.nan)  # the kernel's score: 1 - NID, or MI
    votes = h.sum(axis=(1, 2))
    code = pk.STATISTIC_CODES[statistic]
    for k, (wx, wy) in enumerate(data.kernel_weights()):
        if votes[k] >= 50:
            pk.statistic_kernel(h[k : k + 1], wx, wy, code, s[k : k + 1])
    if statistic == "nid":
        return np.where(np.isnan(s), 1.0, 1.0 - s)
    return np.where(np.isnan(s), 0.0, s)


def swathe_image_statistics(data: SwatheCostData, T_cam_lrf: F64) -> tuple[F64, F64, F64]:
    """Per image ``(NID (n,), MI (n,), votes (n,))`` of one candidate ``T_cam_lrf`` (4, 4)
    (:func:`_per_image`)."""
    h = swathe_histograms(data, T_cam_lrf)
    return _per_image(data, h, "nid"), _per_image(data, h, "mi"), h.sum(axis=(1, 2))


def swathe_statistics(data: SwatheCostData, T_cam_lrf: F64) -> tuple[float, float, float]:
    """(mean NID, mean MI, total votes) over the images of one candidate ``T_cam_lrf`` (4, 4).

    See :func:`swathe_image_statistics`.
    """
    nid, mi, votes = swathe_image_statistics(data, T_cam_lrf)
    return float(nid.mean()), float(mi.mean()), float(votes.sum())


def swathe_objective(data: SwatheCostData, T_cam_lrf: F64, statistic: str) -> float:
    """The value a search minimises at ``T_cam_lrf`` (4, 4): mean NID (``"nid"``) or minus
    mean MI (``"mi"``), scoring only that statistic (the same numbers as
    :func:`swathe_statistics`)."""
    if statistic not in ("nid", "mi"):
        raise InputFormatError(f"statistic: 'nid' or 'mi', got {statistic!r}")
    v = _per_image(data, swathe_histograms(data, T_cam_lrf), statistic)
    return float(v.mean()) if statistic == "nid" else -float(v.mean())
