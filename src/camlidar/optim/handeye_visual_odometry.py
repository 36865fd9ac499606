"""Camera ego-motions from images (up to scale) and the metric scale from the laser motions.

Between images ``k`` and ``k + stride``: Shi–Tomasi corners tracked by pyramidal Lucas–Kanade
with a forward–backward check, undistorted to normalised coordinates by the camera model,
the essential matrix by RANSAC and ``cv2.recoverPose`` for the rotation and the unit
translation direction. The motion is returned as ``T_ck_ck'`` with a unit-norm translation.

The scale of each camera translation is unknown; the hand-eye solve eliminates it (the
translation residual keeps only its part perpendicular to the camera's direction of travel,
see :func:`camlidar.optim.handeye_linear.camera_direction_projectors`), so the metric scale
comes from the laser motions.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from camlidar.data.sensors import Image
from camlidar.errors import InputFormatError, InsufficientDataError
from camlidar.geometry import se3

__all__ = [
    "camera_motions_from_images",
    "image_correspondences",
    "normalised_inliers",
    "relative_pose",
    "track_features",
]

Array = NDArray[np.float64]

MIN_TRACKS = 20


def track_features(
    g0: NDArray[np.uint8],
    g1: NDArray[np.uint8],
    H_1_0: Array | None = None,
    *,
    window: int = 21,
    max_fb_px: float = 0.5,
    max_corners: int = 800,
    quality: float = 0.01,
    min_distance: float = 7.0,
    max_residual: float | None = None,
    affine: bool = False,
    local_affine_px: float | None = None,
) -> tuple[Array, Array]:
    """Corners of ``g0`` tracked into ``g1``: (N, 2) and (N, 2) pixels, checked both ways.

    Args:
        g0, g1: (H, W) grey images.
        H_1_0: optional (3, 3) homography taking pixels of ``g0`` to their predicted place
            in ``g1``, e.g. the infinite homography ``K R_c1_c0 K^-1`` of a predicted camera
            rotation. ``g1`` is warped by it before tracking, so that Lucas–Kanade's
            translational patches only have to follow the parallax: a camera rolling by a
            few degrees turns every patch and biases translational tracking by tenths of a
            pixel. The tracked points are mapped back through ``H_1_0``, so the result is
            exact whatever the prediction's error.
        window: Lucas–Kanade window, pixels.
        max_fb_px: largest forward-backward disagreement kept, pixels.
        max_corners, quality, min_distance: Shi–Tomasi corner selection (OpenCV's
            ``goodFeaturesToTrack``: count, quality relative to the best corner, spacing).
        max_residual: ``None`` keeps every track that passes the forward-backward check.
            A number ``k`` also drops the tracks whose forward Lucas–Kanade residual (mean
            absolute grey difference per pixel of the final patch) exceeds ``k`` times the
            median residual of the kept tracks of this pair. A patch that straddles a depth
            edge holds two surfaces that move differently, so no single shift matches it.
        affine: refine every kept track by Lucas–Kanade with an affine warp of the patch
            (:func:`_refine_affine`, same window). Between views a surface patch is not
            only shifted but sheared and scaled by the parallax (a slanted floor most), and
            a translational patch then settles where the texture's gradients balance, not
            on the corner: an error that pairs with the same first image and similar
            motion share. Tracks whose affine fit fails are dropped.
        local_affine_px: ``None`` (off), or the radius (Gaussian sigma, pixels) of the
            neighbourhood from which each kept track's patch deformation is taken: the
            Jacobian of the flow field of the neighbouring tracks (weighted least squares,
            Cauchy-reweighted, :func:`_local_flow_jacobians`) gives the affine warp
            ``I + J`` of the patch, and the track is re-fitted under that fixed warp, its
            shift alone (:func:`_shift_under_warp`). The same correction of the parallax
            deformation as ``affine``, but the warp comes from the flow of many tracks, not
            from the six-parameter fit of one patch. Tracks whose neighbourhood cannot fix a
            warp (too few or collinear neighbours) keep the identity; fits that do not
            converge or leave the translational track by more than 1 px are dropped.
            Exclusive with ``affine``.
    """
    import cv2

    if local_affine_px is not None:
        if affine:
            raise InputFormatError("track_features: choose one of affine and local_affine_px")
        try:
            radius = float(local_affine_px)
        except (TypeError, ValueError):
            radius = float("nan")
        if not (np.isfinite(radius) and radius > 0):
            raise InputFormatError(
                "track_features: local_affine_px must be a positive radius in pixels (or None), "
                f"got {local_affine_px!r}")

    p0 = cv2.goodFeaturesToTrack(g0, maxCorners=int(max_corners), qualityLevel=float(quality),
                                 minDistance=float(min_distance), blockSize=7)
    if p0 is None or len(p0) == 0:
        return np.zeros((0, 2)), np.zeros((0, 2))
    h, w = g1.shape[:2]
    g1w = g1 if H_1_0 is None else cv2.warpPerspective(
        g1, np.asarray(H_1_0, dtype=np.float64), (w, h),
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_CONSTANT)
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)
    win = (int(window), int(window))
    p1, st1, err = cv2.calcOpticalFlowPyrLK(g0, g1w, p0, None, winSize=win, maxLevel=4,
                                            criteria=crit)
    p0b, st2, _ = cv2.calcOpticalFlowPyrLK(g1w, g0, p1, None, winSize=win, maxLevel=4,
                                           criteria=crit)
    fb = np.linalg.norm((p0 - p0b).reshape(-1, 2), axis=1)
    ok = (st1.ravel() == 1) & (st2.ravel() == 1) & (fb < max_fb_px)
    if max_residual is not None and np.any(ok):
        # OpenCV leaves the residual of a lost track undefined: read only the kept ones.
        res = np.full(ok.shape, np.inf)
        res[ok] = err.ravel()[ok]
        ok &= np.isfinite(res)
        if np.any(ok):
            ok &= res <= float(max_residual) * float(np.median(res[ok]))
    uv0 = p0.reshape(-1, 2)[ok].astype(np.float64)
    uv1 = p1.reshape(-1, 2)[ok].astype(np.float64)
    if affine and uv0.shape[0]:
        uv1, good = _refine_affine(g0, g1w, uv0, uv1, int(window))
        uv0, uv1 = uv0[good], uv1[good]
    if local_affine_px is not None and uv0.shape[0]:
        A = np.eye(2)[None] + _local_flow_jacobians(uv0, uv1 - uv0, float(local_affine_px))
        uv1, good = _shift_under_warp(g0, g1w, uv0, uv1, A, int(window))
        uv0, uv1 = uv0[good], uv1[good]
    if H_1_0 is not None:
        q = np.column_stack([uv1, np.ones(uv1.shape[0])]) @ np.asarray(H_1_0, float).T
        with np.errstate(divide="ignore", invalid="ignore"):
            uv1 = q[:, :2] / q[:, 2:3]
        # Points that the warp brought in from outside the image were tracked on the border
        # fill: drop them.
        inside = (np.all(np.isfinite(uv1), axis=1) & (uv1[:, 0] >= 0) & (uv1[:, 1] >= 0)
                  & (uv1[:, 0] <= w - 1) & (uv1[:, 1] <= h - 1))
        uv0, uv1 = uv0[inside], uv1[inside]
    return uv0, uv1


def _sample(img: NDArray[np.float32], x: Array, y: Array) -> Array:
    """Bilinear samples of ``img`` at pixels (x, y) (any equal shapes), NaN outside."""
    import cv2

    return cv2.remap(img, x.astype(np.float32), y.astype(np.float32), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan).astype(np.float64)


def _patch_setup(
    g0: NDArray[np.uint8], g1: NDArray[np.uint8], uv0: Array, window: int
) -> tuple[Array, Array, NDArray[np.float32], NDArray[np.float32], NDArray[np.float32], Array]:
    """What the patch refinements share: the window's offsets ``ux, uy`` (M,), ``g1`` as
    float32 with its gradients, and the template, ``g0`` about each of ``uv0`` (N, M)."""
    import cv2

    r = (int(window) - 1) / 2.0
    off = np.arange(-r, r + 1.0)
    ux, uy = (a.ravel() for a in np.meshgrid(off, off))  # (M,)
    f1 = g1.astype(np.float32)
    # Central differences (g[x + 1] - g[x - 1]) / 2, sampled bilinearly like g1 itself.
    gx = cv2.Sobel(f1, cv2.CV_32F, 1, 0, ksize=1) * 0.5
    gy = cv2.Sobel(f1, cv2.CV_32F, 0, 1, ksize=1) * 0.5
    T = _sample(g0.astype(np.float32), uv0[:, :1] + ux, uv0[:, 1:] + uy)
    return ux, uy, f1, gx, gy, T


def _refine_affine(
    g0: NDArray[np.uint8], g1: NDArray[np.uint8], uv0: Array, uv1: Array, window: int,
    iterations: int = 15, max_shift_px: float = 1.0,
) -> tuple[Array, NDArray[np.bool_]]:
    """Tracks ``uv0`` (N, 2) of ``g0`` refined in ``g1`` under an affine patch warp.

    Gauss–Newton on ``sum_u (g1(uv1 + A u) - g0(uv0 + u))^2`` over the ``window`` x
    ``window`` offsets ``u`` about each point, in the six parameters of ``uv1`` and ``A``
    (2, 2; identity to start), all tracks at once (bilinear samples). The template is
    ``g0`` about the corner, so the refined ``uv1`` is where the corner itself went.

    Returns:
        ``(uv1, good)``: (N, 2) refined points and (N,) mask of the fits that converged
        within ``max_shift_px`` of the translational track with a well-conditioned system
        and a warp within 30 % of the identity.
    """
    n = uv0.shape[0]
    ux, uy, f1, gx, gy, T = _patch_setup(g0, g1, uv0, window)
    p = uv1.astype(np.float64)
    A = np.repeat(np.eye(2)[None], n, axis=0)
    good = np.all(np.isfinite(T), axis=1)
    active = good.copy()
    H = np.repeat(np.eye(6)[None], n, axis=0)
    for _ in range(iterations):
        i = np.flatnonzero(active)
        if i.size == 0:
            break
        pi, Ai = p[i], A[i]
        x = pi[:, :1] + Ai[:, 0, :1] * ux + Ai[:, 0, 1:] * uy
        y = pi[:, 1:] + Ai[:, 1, :1] * ux + Ai[:, 1, 1:] * uy
        res = _sample(f1, x, y) - T[i]
        sx, sy = _sample(gx, x, y), _sample(gy, x, y)
        finite = np.all(np.isfinite(res), axis=1)
        good[i[~finite]] = False
        res, sx, sy = (np.where(finite[:, None], v, 0.0) for v in (res, sx, sy))
        # Parameters: the shift (2), then A row by row (4).
        J = np.stack([sx, sy, sx * ux, sx * uy, sy * ux, sy * uy], axis=1)  # (n, 6, M)
        Hi = J @ J.transpose(0, 2, 1)
        Hi[~finite] = np.eye(6)
        gi = (J @ res[:, :, None])[:, :, 0]
        with np.errstate(all="ignore"):
            d = -np.linalg.solve(Hi + 1e-9 * np.eye(6), gi[:, :, None])[:, :, 0]
        d[~finite] = 0.0
        H[i] = Hi
        p[i] += d[:, :2]
        A[i] += d[:, 2:].reshape(-1, 2, 2)
        active[i[np.all(np.abs(d[:, :2]) < 1e-3, axis=1) | ~finite]] = False
    # Converged (last step below a thousandth of a pixel) and well posed: the Gauss-Newton
    # matrix far from singular (texture in both directions over the patch).
    good &= ~active
    ev = np.linalg.eigvalsh(H)
    good &= ev[:, 0] > 1e-6 * ev[:, -1]
    good &= np.all(np.isfinite(p), axis=1)
    good &= np.linalg.norm(p - uv1, axis=1) <= max_shift_px
    good &= np.all(np.abs(A - np.eye(2)) < 0.3, axis=(1, 2))
    return p, good


def _local_flow_jacobians(
    uv: Array, flow: Array, sigma_px: float, scale_px: float = 0.3, iterations: int = 8,
) -> Array:
    """Jacobian (N, 2, 2) of the flow field ``flow`` (N, 2) about each point ``uv`` (N, 2).

    At every point a local affine flow ``f(x) = f_i + J_i (x - uv_i)`` is fitted to the
    tracks within ``3 sigma_px``, Gaussian weights of scale ``sigma_px``, by iteratively
    reweighted least squares with Cauchy weights on the residuals: a neighbourhood that
    straddles a depth edge holds a second surface moving differently, and a weight that
    falls off keeps the fit on the point's own surface. The first weights compare each
    neighbour's flow with the point's own (scale ``4 scale_px``, the flow varying over the
    neighbourhood), the later ones the residuals of the last fit (scale ``scale_px``).
    ``J[i, k, l]`` is ``d flow_k / d x_l``. Where the neighbourhood cannot fix it (total
    weight below 6 or the weighted spread of the offsets below ``sigma_px / 4`` in some
    direction), ``J`` is 0.
    """
    from scipy.spatial import cKDTree

    n = uv.shape[0]
    J = np.zeros((n, 2, 2))
    if n < 3:
        return J
    pairs = cKDTree(uv).query_pairs(3.0 * float(sigma_px), output_type="ndarray")
    i = np.concatenate([pairs[:, 0], pairs[:, 1], np.arange(n)])
    j = np.concatenate([pairs[:, 1], pairs[:, 0], np.arange(n)])
    d = uv[j] - uv[i]  # (P, 2) offsets of the neighbours
    w0 = np.exp(-np.sum(d**2, axis=1) / (2.0 * float(sigma_px) ** 2))
    Z = np.column_stack([np.ones(len(i)), d])  # (P, 3) design row: 1, dx, dy
    F = flow[j]
    w = w0 / (1.0 + (np.linalg.norm(F - flow[i], axis=1) / (4.0 * scale_px)) ** 2)
    sol: Array = np.zeros((n, 3, 2))
    N = np.zeros((n, 3, 3))
    for _ in range(iterations):
        for a in range(3):
            for b in range(a, 3):
                N[:, a, b] = N[:, b, a] = np.bincount(i, w * Z[:, a] * Z[:, b], minlength=n)
        rhs = np.stack([np.stack([np.bincount(i, w * Z[:, a] * F[:, k], minlength=n)
                                  for k in range(2)], axis=1) for a in range(3)], axis=1)
        with np.errstate(all="ignore"):
            sol = np.asarray(np.linalg.solve(N + 1e-9 * np.eye(3), rhs), dtype=np.float64)
        r = np.linalg.norm(F - np.einsum("pa,pak->pk", Z, sol[i]), axis=1)
        w = w0 / (1.0 + (r / scale_px) ** 2)
    # Well posed: enough weight, and offsets spread in both directions (weighted covariance
    # of the offsets, eigenvalues).
    tot = N[:, 0, 0]
    with np.errstate(all="ignore"):
        mean = N[:, 0, 1:] / tot[:, None]
        cov = N[:, 1:, 1:] / tot[:, None, None] - mean[:, :, None] * mean[:, None, :]
    cov = np.where(np.isfinite(cov), cov, 0.0)
    posed = (tot >= 6.0) & (np.linalg.eigvalsh(cov)[:, 0] >= (float(sigma_px) / 4.0) ** 2)
    posed &= np.all(np.isfinite(sol), axis=(1, 2))
    J[posed] = sol[posed, 1:, :].transpose(0, 2, 1)
    return J


def _shift_under_warp(
    g0: NDArray[np.uint8], g1: NDArray[np.uint8], uv0: Array, uv1: Array, A: Array,
    window: int, iterations: int = 10, max_shift_px: float = 1.0,
) -> tuple[Array, NDArray[np.bool_]]:
    """Tracks ``uv0`` (N, 2) of ``g0`` re-fitted in ``g1`` under the fixed patch warps ``A``.

    Gauss–Newton on ``sum_u (g1(uv1 + A u) - g0(uv0 + u))^2`` over the ``window`` x
    ``window`` offsets ``u``, in the shift ``uv1`` only (``A`` (N, 2, 2) held), from the
    given ``uv1`` (N, 2), all tracks at once (bilinear samples, as :func:`_refine_affine`).

    Returns:
        ``(uv1, good)``: (N, 2) re-fitted points and (N,) mask of the fits that converged
        (last step below a thousandth of a pixel) within ``max_shift_px`` of the given
        ``uv1`` with a well-conditioned system and a warp within 30 % of the identity.
    """
    ux, uy, f1, gx, gy, T = _patch_setup(g0, g1, uv0, window)
    wx = A[:, 0, :1] * ux + A[:, 0, 1:] * uy  # (N, M) warped offsets
    wy = A[:, 1, :1] * ux + A[:, 1, 1:] * uy
    p = uv1.astype(np.float64).copy()
    good = np.all(np.isfinite(T), axis=1) & np.all(np.abs(A - np.eye(2)) < 0.3, axis=(1, 2))
    active = good.copy()
    cond = np.zeros(p.shape[0])
    for _ in range(iterations):
        k = np.flatnonzero(active)
        if k.size == 0:
            break
        x, y = p[k, :1] + wx[k], p[k, 1:] + wy[k]
        res = _sample(f1, x, y) - T[k]
        sx, sy = _sample(gx, x, y), _sample(gy, x, y)
        finite = np.all(np.isfinite(res), axis=1)
        good[k[~finite]] = False
        res, sx, sy = (np.where(finite[:, None], v, 0.0) for v in (res, sx, sy))
        a, b, c = np.sum(sx * sx, 1), np.sum(sx * sy, 1), np.sum(sy * sy, 1)
        u, v = np.sum(sx * res, 1), np.sum(sy * res, 1)
        det = a * c - b * b
        with np.errstate(all="ignore"):
            step = -np.column_stack([c * u - b * v, a * v - b * u]) / det[:, None]
            # Smaller over larger eigenvalue of the 2 x 2 Gauss-Newton matrix.
            disc = np.sqrt(((a - c) / 2.0) ** 2 + b * b)
            cond[k] = ((a + c) / 2.0 - disc) / ((a + c) / 2.0 + disc)
        step[~finite | ~np.isfinite(step).all(axis=1)] = 0.0
        p[k] += step
        active[k[np.all(np.abs(step) < 1e-3, axis=1) | ~finite]] = False
    good &= ~active
    good &= cond > 1e-6
    good &= np.all(np.isfinite(p), axis=1)
    good &= np.linalg.norm(p - uv1, axis=1) <= max_shift_px
    return p, good


def _normalised_tracks(uv0: Array, uv1: Array, camera: Any) -> tuple[Array, Array]:
    """Undistorted normalised coordinates (N, 2), (N, 2) of the tracks in front of the camera.

    Raises:
        InsufficientDataError: fewer than ``MIN_TRACKS`` tracks survive.
    """
    r0 = camera.unproject(uv0)
    r1 = camera.unproject(uv1)
    ok = np.all(np.isfinite(r0), axis=1) & np.all(np.isfinite(r1), axis=1)
    ok &= (r0[:, 2] > 1e-6) & (r1[:, 2] > 1e-6)
    x0 = (r0[ok, :2] / r0[ok, 2:3]).astype(np.float64)
    x1 = (r1[ok, :2] / r1[ok, 2:3]).astype(np.float64)
    if x0.shape[0] < MIN_TRACKS:
        raise InsufficientDataError(
            f"only {x0.shape[0]} feature tracks (need {MIN_TRACKS}): the images have too "
            "little texture or overlap"
        )
    return x0, x1


def relative_pose(uv0: Array, uv1: Array, camera: Any, threshold_px: float = 1.0) -> Array:
    """``T_c0_c1`` (4, 4) with unit translation from pixel tracks (N, 2) -> (N, 2).

    Raises:
        InsufficientDataError: too few tracks or RANSAC inliers.
    """
    import cv2

    x0, x1 = _normalised_tracks(uv0, uv1, camera)
    f = float(camera.K[0, 0])
    E, mask = cv2.findEssentialMat(x0, x1, np.eye(3), method=cv2.RANSAC, prob=0.999,
                                   threshold=threshold_px / f)
    if E is None or E.shape != (3, 3):
        raise InsufficientDataError("the essential matrix could not be estimated")
    n_in, R, t, _ = cv2.recoverPose(E, x0, x1, np.eye(3), mask=mask)
    if n_in < MIN_TRACKS:
        raise InsufficientDataError(
            f"only {n_in} tracks agree with one motion (need {MIN_TRACKS}): too little "
            "texture, or a scene too far or too flat for this baseline"
        )
    inl = mask.ravel() > 0
    R, t = _refine_sampson(x0[inl], x1[inl], np.asarray(R, float),
                           np.asarray(t, float).ravel(), f)
    # recoverPose: x1 = R x0 + t, i.e. [R, t] = T_c1_c0; invert for T_c0_c1.
    T_c1_c0 = se3.make_transform(R, t)
    T = se3.inverse(T_c1_c0)
    n = float(np.linalg.norm(T[:3, 3]))
    if n > 0:
        T[:3, 3] /= n
    return T


def _refine_sampson(x0: Array, x1: Array, R: Array, t: Array, f: float) -> tuple[Array, Array]:
    """Polish ``(R, t)`` (``x1 = R x0 + t``, |t| = 1) on RANSAC inliers by the Sampson error.

    RANSAC keeps the best minimal-sample model, which fits the inliers noticeably worse
    than the least-squares motion; the camera motions feed a calibration, so polish them.
    """
    from scipy.optimize import least_squares

    t = t / np.linalg.norm(t)
    # Two directions perpendicular to t span the unit-sphere update of the translation.
    b1 = np.cross(t, [1.0, 0.0, 0.0])
    if np.linalg.norm(b1) < 0.1:
        b1 = np.cross(t, [0.0, 1.0, 0.0])
    b1 /= np.linalg.norm(b1)
    b2 = np.cross(t, b1)
    X0 = np.column_stack([x0, np.ones(len(x0))])
    X1 = np.column_stack([x1, np.ones(len(x1))])

    def model(p: Array) -> tuple[Array, Array]:
        Rp = se3.so3_exp(p[:3]) @ R
        tp = t + p[3] * b1 + p[4] * b2
        return Rp, tp / np.linalg.norm(tp)

    def fun(p: Array) -> Array:
        Rp, tp = model(p)
        E = se3.hat(tp) @ Rp
        Ex0 = X0 @ E.T
        Etx1 = X1 @ E
        num = np.sum(X1 * Ex0, axis=1)
        den = Ex0[:, 0] ** 2 + Ex0[:, 1] ** 2 + Etx1[:, 0] ** 2 + Etx1[:, 1] ** 2
        return f * num / np.sqrt(np.maximum(den, 1e-300))

    sol = least_squares(fun, np.zeros(5), loss="huber", f_scale=1.0, xtol=1e-12, ftol=1e-12)
    return model(sol.x)


def camera_motions_from_images(
    images: Sequence[Image], camera: Any, stride: int = 1
) -> tuple[Array, NDArray[np.bool_], list[str]]:
    """Camera motions ``T_ck_ck+stride`` with unit translations, from images.

    Returns:
        (M, 4, 4) motions (identity where a pair failed), (M,) mask of pairs that worked,
        and one reason per failed pair (``"images 3 and 4: only 5 feature tracks ..."``).
    """
    grey = [np.clip(img.grey() * 255.0 + 0.5, 0, 255).astype(np.uint8) for img in images]
    pairs = [(k, k + stride) for k in range(len(images) - stride)]
    if not pairs:
        raise InsufficientDataError(f"need at least {stride + 1} images, got {len(images)}")
    out = np.repeat(np.eye(4)[None], len(pairs), axis=0)
    ok = np.zeros(len(pairs), dtype=bool)
    reasons = []
    for i, (a, b) in enumerate(pairs):
        uv0, uv1 = track_features(grey[a], grey[b])
        try:
            out[i] = relative_pose(uv0, uv1, camera)
            ok[i] = True
        except InsufficientDataError as exc:
            reasons.append(f"images {a} and {b}: {exc}")
    return out, ok, reasons


def normalised_inliers(
    uv0: Array, uv1: Array, camera: Any, threshold_px: float = 1.0
) -> tuple[Array, Array]:
    """Undistorted normalised coordinates (N, 2), (N, 2) of the RANSAC-essential inliers.

    Raises:
        InsufficientDataError: too few tracks or inliers.
    """
    import cv2

    x0, x1 = _normalised_tracks(uv0, uv1, camera)
    E, mask = cv2.findEssentialMat(x0, x1, np.eye(3), method=cv2.RANSAC, prob=0.999,
                                   threshold=threshold_px / float(camera.K[0, 0]))
    if E is None or mask is None:
        raise InsufficientDataError("the essential matrix could not be estimated")
    inl = mask.ravel() > 0
    if int(inl.sum()) < MIN_TRACKS:
        raise InsufficientDataError(
            f"only {int(inl.sum())} tracks agree with one motion (need {MIN_TRACKS})"
        )
    return x0[inl], x1[inl]


def image_correspondences(
    images: Sequence[Image],
    camera: Any,
    stride: int = 1,
    *,
    pairs: Sequence[tuple[int, int]] | None = None,
    rotations: Sequence[Array] | None = None,
    window: int = 21,
    max_fb_px: float = 0.5,
    threshold_px: float = 1.0,
    max_corners: int = 800,
    quality: float = 0.01,
    min_distance: float = 7.0,
    max_residual: float | None = None,
    affine: bool = False,
    local_affine_px: float | None = None,
) -> tuple[list[tuple[Array, Array] | None], list[str]]:
    """Per image pair: RANSAC-inlier correspondences or ``None``.

    Args:
        images: the sequence; camera: its model.
        stride: pairs ``(k, k + stride)`` when ``pairs`` is not given.
        pairs: the image index pairs ``(a, b)`` to match.
        rotations: per pair, the predicted rotation ``R_ca_cb`` (3, 3) of camera ``b`` in
            camera ``a`` (pinhole part only), used to pre-warp image ``b``
            (:func:`track_features`); ``None`` tracks without prediction.
        window, max_fb_px: Lucas–Kanade window and forward-backward threshold, pixels.
        threshold_px: RANSAC threshold on the essential matrix, pixels.
        max_corners, quality, min_distance: corner selection, see :func:`track_features`.
        max_residual: optional cut on the Lucas–Kanade residual relative to the pair's
            median, see :func:`track_features`.
        affine: refine the tracks under an affine patch warp, see :func:`track_features`.
        local_affine_px: re-fit the tracks under the patch warp of their neighbours' flow
            (radius in pixels, ``None`` off), see :func:`track_features`.

    Returns:
        one ``(x0, x1)`` of normalised coordinates (or ``None`` when the pair failed) per
        pair, and the reasons of the failures.
    """
    grey = [np.clip(img.grey() * 255.0 + 0.5, 0, 255).astype(np.uint8) for img in images]
    if pairs is None:
        pairs = [(a, a + stride) for a in range(len(images) - stride)]
    if rotations is not None and len(rotations) != len(pairs):
        raise InsufficientDataError(f"{len(rotations)} rotations for {len(pairs)} image pairs")
    K = np.asarray(camera.K, dtype=np.float64)
    K_inv = np.linalg.inv(K)
    out: list[tuple[Array, Array] | None] = []
    reasons = []
    for i, (a, b) in enumerate(pairs):
        H = None if rotations is None else K @ np.asarray(rotations[i], float).T @ K_inv
        uv0, uv1 = track_features(grey[a], grey[b], H, window=window, max_fb_px=max_fb_px,
                                  max_corners=max_corners, quality=quality,
                                  min_distance=min_distance, max_residual=max_residual,
                                  affine=affine, local_affine_px=local_affine_px)
        try:
            out.append(normalised_inliers(uv0, uv1, camera, threshold_px))
        except InsufficientDataError as exc:
            out.append(None)
            reasons.append(f"images {a} and {b}: {exc}")
    return out, reasons
