"""Optic flow of the laser plane and the optic-flow constraint residual (seed 000, §4.2).

Model
-----
Camera optical frame ``c`` (x right, y down, z forward), LRF frame ``l`` scanning its own
``z = 0`` plane, extrinsic ``T_cam_lrf = (R, t)``: ``P_c = R P_l + t``.

*Image motion of a static point.* Let the camera move with a constant body twist
``xi_c = (v, w)`` (translation first, both in the camera frame, per unit time), so its pose
after time ``s`` in its own earlier frame is ``T_c0_cs = Exp(s xi_c)``. A static point has
camera coordinates ``P(s) = Exp(-s xi_c) P(0)``, hence (eq. 19)::

    dP/ds = -w x P - v.

With normalised coordinates ``x = X / Z``, ``y = Y / Z``, ``dx/ds = (dX - x dZ) / Z`` and
``dy/ds = (dY - y dZ) / Z``; writing out ``-w x P - v`` gives (eq. 20)::

    u = -(vx / Z + wy) + x vz / Z + y wz - x^2 wy + x y wx
    v = -(vy / Z - wx) + y vz / Z - x wz + y^2 wx - x y wy.

*Laser plane.* The points the LRF measures lie on its plane ``e3 . P_l = 0``, i.e. in the
camera frame ``n . P_c = d`` with ``n = R e3`` and ``d = n . t``. For ``P_c = Z (x, y, 1)``
this is ``1 / Z = A + B x + C y`` with ``(B, C, A) = n / d`` (the seed's ``A, B, C``);
``d = 0`` (camera centre on the laser plane) makes the plane project to a line and the model
singular. Substituting ``1 / Z`` into eq. 20 and collecting powers of ``x`` and ``y`` gives
the eight-parameter quadratic flow of a plane (eq. 21)::

    u = a + b x + c y + g x^2 + h x y
    v = d + e x + f y + g x y + h y^2

    a = -A vx - wy        b = A vz - B vx        c = wz - C vx
    d = -A vy + wx        e = -wz - B vy         f = A vz - C vy
    g = B vz - wy         h = C vz + wx.

(The seed prints ``wx`` in ``a`` and ``c``; the derivation gives ``wy`` and ``wz``, which
the finite-difference tests confirm.)

*Fiducial motion.* With the LRF twist ``xi_l`` (its motion ``B = Exp(xi_l)`` between two
frames, from odometry or scan matching), the camera twist is ``xi_c = Ad(T_cam_lrf) xi_l``
because ``A = X B X^-1`` for ``X = T_cam_lrf``.

Residual
--------
For a frame pair (images ``I0``, ``I1``, scan taken with ``I0``) the brightness constancy
``I(p(s), s) = const`` linearised gives the optic-flow constraint (eq. 22)
``Ix u + Iy v + It = 0``. :func:`residuals_known_motion` evaluates it at the laser points'
image positions at mid-time ``s = 1/2`` (``P_mid = Exp(-xi_c / 2) X P_l``), where the
central difference ``It = I1 - I0`` and the averaged gradients ``(grad I0 + grad I1) / 2``
are second-order accurate, with the flow of eq. 21 converted to pixels by the projection
Jacobian (so distortion is handled). The laser plane used there is the one scanned at
``s = 0`` expressed in the mid-time camera frame: the points are static, the plane moves
with the robot. This form is exact for infinitesimal motion (the analytic tests reach 1e-9)
but its linearisation about zero displacement fails once the image motion exceeds the
smoothing scale, so :func:`residuals_warped` linearises about the predicted displacement
instead (it compares ``S1`` at the predicted position in the second frame with ``S0`` at
the first), the warping of coarse-to-fine optic flow.

Each residual is divided by ``sqrt(|grad I|^2 + eps^2)``. With ``eps`` well below the
image gradients it is the normal-flow error in pixels; a larger ``eps`` weighs weakly
textured points less (their normal flow is mostly noise). Known fiducial motion gives
eq. 23; without it, either the per-pair LRF twists are estimated jointly (same residual)
or the eight parameters of each pair are eliminated by linear least squares (eq. 24, the
seed's formulation; the residual then depends on the extrinsic only through the image
positions).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numba
import numpy as np
from numpy.typing import NDArray

from camlidar.errors import DegenerateConfigurationError, InputFormatError
from camlidar.geometry import se3

__all__ = [
    "DerivativeSampler",
    "FlowPair",
    "ImageDerivatives",
    "camera_twist",
    "eight_parameter_design",
    "eight_parameters",
    "flow_eight_parameter",
    "flow_of_points",
    "laser_plane_in_camera",
    "midframe",
    "pixel_flow",
    "residuals_eight_parameter",
    "residuals_known_motion",
    "residuals_warped",
]

Array = NDArray[np.float64]
Mask = NDArray[np.bool_]


# --- the flow model ------------------------------------------------------------------------


def laser_plane_in_camera(T_cam_lrf: Array) -> Array:
    """Inverse-depth plane ``(A, B, C)`` with ``1 / Z = A + B x + C y`` on the LRF plane.

    Args:
        T_cam_lrf: (4, 4) extrinsic.

    Raises:
        DegenerateConfigurationError: the camera centre lies on the laser plane (``d = 0``).
    """
    n = T_cam_lrf[:3, 2]
    d = float(n @ T_cam_lrf[:3, 3])
    if abs(d) < 1e-9:
        raise DegenerateConfigurationError(
            "the camera centre lies on the laser plane: the laser points project to a line "
            "and their optic flow does not constrain the extrinsic"
        )
    return np.array([n[2] / d, n[0] / d, n[1] / d])


def eight_parameters(abc: Array, omega_cam: Array, v_cam: Array) -> Array:
    """The eight flow parameters ``(a, b, c, d, e, f, g, h)`` of eq. 21.

    Args:
        abc: (3,) plane ``(A, B, C)`` from :func:`laser_plane_in_camera`.
        omega_cam: (3,) angular velocity of the camera, camera frame (rad per unit time).
        v_cam: (3,) translational velocity of the camera, camera frame.
    """
    A, B, C = abc
    wx, wy, wz = omega_cam
    vx, vy, vz = v_cam
    return np.array([
        -A * vx - wy, A * vz - B * vx, wz - C * vx,
        -A * vy + wx, -wz - B * vy, A * vz - C * vy,
        B * vz - wy, C * vz + wx,
    ])


def eight_parameter_design(xy: Array) -> Array:
    """(2N, 8) matrix ``M`` with ``[u_0, v_0, u_1, v_1, ...] = M @ (a..h)`` at ``xy`` (N, 2)."""
    x, y = xy[:, 0], xy[:, 1]
    n = xy.shape[0]
    M = np.zeros((n, 2, 8))
    one = np.ones(n)
    M[:, 0, 0], M[:, 0, 1], M[:, 0, 2] = one, x, y
    M[:, 0, 6], M[:, 0, 7] = x * x, x * y
    M[:, 1, 3], M[:, 1, 4], M[:, 1, 5] = one, x, y
    M[:, 1, 6], M[:, 1, 7] = x * y, y * y
    return M.reshape(2 * n, 8)


def flow_eight_parameter(xy: Array, params: Array) -> Array:
    """Normalised-image flow of eq. 21: ``xy`` (N, 2) normalised coords -> (N, 2) ``(u, v)``."""
    a, b, c, d, e, f, g, h = params
    x, y = xy[:, 0], xy[:, 1]
    u = a + b * x + c * y + g * x * x + h * x * y
    v = d + e * x + f * y + g * x * y + h * y * y
    return np.stack([u, v], axis=1)


def flow_of_points(P_cam: Array, omega_cam: Array, v_cam: Array) -> Array:
    """Normalised-image flow of eq. 20 for points ``P_cam`` (N, 3) in the camera frame."""
    X, Y, Z = P_cam[:, 0], P_cam[:, 1], P_cam[:, 2]
    x, y, iz = X / Z, Y / Z, 1.0 / Z
    wx, wy, wz = omega_cam
    vx, vy, vz = v_cam
    u = -(vx * iz + wy) + x * vz * iz + y * wz - x * x * wy + x * y * wx
    v = -(vy * iz - wx) + y * vz * iz - x * wz + y * y * wx - x * y * wy
    return np.stack([u, v], axis=1)


def camera_twist(T_cam_lrf: Array, xi_lrf: Array) -> Array:
    """Camera body twist ``(v, w)`` (6,) from the LRF body twist ``xi_lrf`` (6,): ``Ad(X) xi``."""
    out: Array = se3.adjoint(T_cam_lrf) @ np.asarray(xi_lrf, dtype=np.float64)
    return out


def midframe(T_cam_lrf: Array, xi_cam: Array, P_lrf: Array) -> tuple[Array, Array]:
    """Laser points and extrinsic in the camera frame at mid-time ``s = 1/2``.

    Returns:
        ``(P_mid (N, 3), T_mid_lrf (4, 4))``: points in the mid-time camera frame and the
        pose of the (first-frame) LRF there.
    """
    T_mid_lrf = se3.se3_exp(-0.5 * np.asarray(xi_cam)) @ T_cam_lrf
    return se3.transform_points(T_mid_lrf, P_lrf), T_mid_lrf


def pixel_flow(camera: Any, xy: Array, flow_xy: Array) -> tuple[Array, Array]:
    """Pixels and pixel flow of normalised points ``xy`` (N, 2) moving with ``flow_xy`` (N, 2).

    Uses the camera's projection Jacobian at ``(x, y, 1)``, so lens distortion is honoured.

    Returns:
        ``(uv (N, 2), duv (N, 2))``; NaN rows outside the camera's domain.
    """
    P1 = np.column_stack([xy, np.ones(xy.shape[0])])
    uv, J = camera.project_with_jacobian(P1)
    duv = J[:, :, 0] * flow_xy[:, :1] + J[:, :, 1] * flow_xy[:, 1:]
    return uv, duv


# --- image derivatives ---------------------------------------------------------------------


class DerivativeSampler(Protocol):
    """Spatio-temporal image derivatives at mid-time of a frame pair, sampled at pixels."""

    def sample(self, uv: Array) -> tuple[Array, Mask]:
        """``uv`` (N, 2) pixels -> ``(D (N, 3) = (Ix, Iy, It), valid (N,))``."""
        ...


@numba.njit(cache=True, nogil=True)
def _cubic_weights_at(t: float, out: NDArray[np.float64]) -> None:
    """Keys cubic-convolution weights (a = -1/2, C1) of the fractional offset ``t`` into
    ``out`` (4,)."""
    t2 = t * t
    t3 = t2 * t
    out[0] = -0.5 * t3 + t2 - 0.5 * t
    out[1] = 1.5 * t3 - 2.5 * t2 + 1.0
    out[2] = -1.5 * t3 + 2.0 * t2 + 0.5 * t
    out[3] = 0.5 * t3 - 0.5 * t2


@numba.njit(cache=True, nogil=True)
def _sample_stack_kernel(
    stack: NDArray[np.float32], channels: NDArray[np.int64], uv: NDArray[np.float64],
    out: NDArray[np.float64], ok: NDArray[np.bool_],
) -> None:
    """Fill ``out`` (N, len(channels)) and ``ok`` (N,); see :func:`_sample_stack`."""
    _, h, w = stack.shape
    wu = np.empty(4)
    wv = np.empty(4)
    for n in range(uv.shape[0]):
        u, v = uv[n, 0], uv[n, 1]
        # NaN fails every comparison and is invalid too.
        inside = (u >= 1.0) and (u < w - 2.0) and (v >= 1.0) and (v < h - 2.0)
        ok[n] = inside
        if not inside:
            for k in range(channels.size):
                out[n, k] = 0.0
            continue
        iu = int(np.floor(u))
        iv = int(np.floor(v))
        _cubic_weights_at(u - iu, wu)
        _cubic_weights_at(v - iv, wv)
        for k in range(channels.size):
            img = stack[channels[k]]
            s = 0.0
            for j in range(4):
                acc = 0.0
                for i in range(4):
                    acc += wu[i] * img[iv + j - 1, iu + i - 1]
                s += wv[j] * acc
            out[n, k] = s


def _sample_stack(
    stack: NDArray[np.float32], channels: tuple[int, ...], uv: Array
) -> tuple[Array, Mask]:
    """Cubic-convolution samples of the ``channels`` of ``stack`` (C, H, W) at ``uv`` (N, 2).

    Returns ``((N, len(channels)) values, valid (N,))``; points within 2 px of the border
    (and NaN pixels) are invalid, their value 0. One fused pass over the points: the
    optimisers call this tens of thousands of times on a few hundred laser points, where
    numpy's per-tap gathers and temporaries cost several times the arithmetic.
    """
    uv = np.ascontiguousarray(uv, dtype=np.float64)
    out = np.empty((uv.shape[0], len(channels)))
    ok = np.empty(uv.shape[0], dtype=np.bool_)
    _sample_stack_kernel(stack, np.asarray(channels, dtype=np.int64), uv, out, ok)
    return out, ok


@dataclass(frozen=True, eq=False)
class ImageDerivatives:
    """Smoothed images and derivatives of a frame pair, sampled by cubic convolution.

    Attributes:
        stack: (9, H, W) float32 channels ``Ix, Iy, It`` (mid-time: averaged gradients and
            ``S1 - S0``), ``S0, S1`` (smoothed images) and ``Ix0, Iy0, Ix1, Iy1`` (their
            gradients); intensity units (0..1) per pixel and per frame.
        sigma: Gaussian smoothing std, pixels.
        gradient_rms: RMS of ``|grad I|`` over the image, intensity per pixel.
    """

    stack: NDArray[np.float32]
    sigma: float
    gradient_rms: float

    @classmethod
    def from_images(cls, I0: NDArray[Any], I1: NDArray[Any], sigma: float) -> ImageDerivatives:
        """Gaussian-smooth both (H, W) grey images (0..1), Scharr gradients, ``It = S1 - S0``."""
        import cv2

        if I0.shape != I1.shape or I0.ndim != 2:
            raise InputFormatError(
                f"optic flow: image pair shapes differ or are not grey: {I0.shape}, {I1.shape}"
            )
        if not sigma > 0:
            raise InputFormatError(f"optic flow: smoothing sigma must be > 0, got {sigma}")
        S0 = cv2.GaussianBlur(np.asarray(I0, np.float64), (0, 0), float(sigma))
        S1 = cv2.GaussianBlur(np.asarray(I1, np.float64), (0, 0), float(sigma))
        # Scharr's kernel sums to 32 per unit slope.
        g = [cv2.Scharr(S, cv2.CV_64F, dx, 1 - dx) / 32.0 for S in (S0, S1) for dx in (1, 0)]
        Ix, Iy = 0.5 * (g[0] + g[2]), 0.5 * (g[1] + g[3])
        stack = np.stack([Ix, Iy, S1 - S0, S0, S1, *g]).astype(np.float32)
        rms = float(np.sqrt(np.mean(Ix * Ix + Iy * Iy)))
        stack.setflags(write=False)
        return cls(stack, float(sigma), rms)

    def sample(self, uv: Array) -> tuple[Array, Mask]:
        """``uv`` (N, 2) pixels -> ``((N, 3) (Ix, Iy, It), valid (N,))``; 2-px border invalid."""
        return _sample_stack(self.stack, (0, 1, 2), uv)

    def brightness_change(self, uv0: Array, uv1: Array) -> tuple[Array, Mask]:
        """Warped brightness change between the frames at matched pixels.

        Args:
            uv0: (N, 2) pixels in the first image; uv1: (N, 2) in the second.

        Returns:
            ``((N, 3) (gx, gy, S1(uv1) - S0(uv0)), valid (N,))`` with ``(gx, gy)`` the mean of
            the two images' gradients at the matched pixels.
        """
        a, ok0 = _sample_stack(self.stack, (3, 5, 6), uv0)
        b, ok1 = _sample_stack(self.stack, (4, 7, 8), uv1)
        out = np.stack([0.5 * (a[:, 1] + b[:, 1]), 0.5 * (a[:, 2] + b[:, 2]), b[:, 0] - a[:, 0]],
                       axis=1)
        return out, ok0 & ok1


# --- residuals -----------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class FlowPair:
    """One frame pair for the differential method.

    Attributes:
        P_lrf: (N, 3) laser points of the scan taken with the first image, LRF frame.
        derivatives: the pair's image derivatives (mid-time).
        xi_lrf: (6,) LRF body twist over the pair, ``log(T_l0_l1)``, or ``None`` (unknown).
    """

    P_lrf: Array
    derivatives: DerivativeSampler
    xi_lrf: Array | None = None


def _normal_flow(D: Array, duv: Array, eps: float) -> Array:
    r = D[:, 0] * duv[:, 0] + D[:, 1] * duv[:, 1] + D[:, 2]
    return r / np.sqrt(D[:, 0] ** 2 + D[:, 1] ** 2 + eps * eps)


def residuals_known_motion(
    T_cam_lrf: Array, xi_lrf: Array, P_lrf: Array, camera: Any,
    derivatives: DerivativeSampler, eps: float,
) -> tuple[Array, Mask]:
    """Optic-flow constraint (eq. 22-23) at the laser points for a known LRF twist.

    Args:
        T_cam_lrf: (4, 4) extrinsic.
        xi_lrf: (6,) LRF body twist over the pair (translation first).
        P_lrf: (N, 3) laser points at the first frame, LRF frame.
        camera: camera model of the images.
        derivatives: the pair's mid-time derivatives.
        eps: gradient regulariser of the normal-flow normalisation (intensity / pixel).

    Returns:
        ``(r (N,), valid (N,))``: normal-flow errors in pixels (0 where not valid: behind the
        camera or outside the image).
    """
    xi_c = camera_twist(T_cam_lrf, xi_lrf)
    P_mid, T_mid_lrf = midframe(T_cam_lrf, xi_c, P_lrf)
    front = P_mid[:, 2] > 1e-6
    Z = np.where(front, P_mid[:, 2], 1.0)
    xy = P_mid[:, :2] / Z[:, None]
    params = eight_parameters(laser_plane_in_camera(T_mid_lrf), xi_c[3:], xi_c[:3])
    uv, duv = pixel_flow(camera, xy, flow_eight_parameter(xy, params))
    D, ok = derivatives.sample(uv)
    ok &= front & np.all(np.isfinite(duv), axis=1)
    r = np.where(ok, _normal_flow(D, np.nan_to_num(duv), eps), 0.0)
    return r, ok


def residuals_warped(
    T_cam_lrf: Array, xi_lrf: Array, P_lrf: Array, camera: Any,
    derivatives: ImageDerivatives, eps: float,
) -> tuple[Array, Mask]:
    """Brightness constancy at the laser points' exact image positions in both frames.

    ``r = (S1(uv1) - S0(uv0)) / sqrt(|g|^2 + eps^2)`` with ``uv0 = pi(X P_l)``,
    ``uv1 = pi(Exp(-xi_c) X P_l)`` and ``g`` the mean gradient at the two positions. Since
    ``uv1 - uv0`` is the integral of the flow of eq. 21, this is eq. 22 linearised about the
    predicted displacement instead of about zero (warping, as coarse-to-fine optic-flow
    estimation does), so it stays valid for displacements larger than the smoothing scale.

    Returns:
        ``(r (N,), valid (N,))``, normal-flow error in pixels, 0 where not valid.
    """
    xi_c = camera_twist(T_cam_lrf, xi_lrf)
    P0 = se3.transform_points(T_cam_lrf, P_lrf)
    P1 = se3.transform_points(se3.se3_exp(-np.asarray(xi_c)), P0)
    uv0, uv1 = camera.project(P0), camera.project(P1)
    D, ok = derivatives.brightness_change(uv0, uv1)
    r = np.where(ok, D[:, 2] / np.sqrt(D[:, 0] ** 2 + D[:, 1] ** 2 + eps * eps), 0.0)
    return r, ok


def residuals_eight_parameter(
    T_cam_lrf: Array, P_lrf: Array, camera: Any, derivatives: DerivativeSampler, eps: float,
    inner_iterations: int = 2,
) -> tuple[Array, Mask, Array]:
    """Eq. 24: per-pair eight flow parameters eliminated by linear least squares.

    The image positions are those at the first frame shifted by half the fitted flow (the
    mid-time positions), refitted ``inner_iterations`` times.

    Returns:
        ``(r (N,), valid (N,), params (8,))``: normal-flow errors of the best eight-parameter
        flow, in pixels (0 where not valid).
    """
    P = se3.transform_points(T_cam_lrf, P_lrf)
    front = P[:, 2] > 1e-6
    Z = np.where(front, P[:, 2], 1.0)
    xy0 = P[:, :2] / Z[:, None]
    params = np.zeros(8)
    r = np.zeros(P.shape[0])
    ok = np.zeros(P.shape[0], dtype=bool)
    for _ in range(max(1, int(inner_iterations)) + 1):
        xy = xy0 + 0.5 * flow_eight_parameter(xy0, params)
        uv, J = camera.project_with_jacobian(np.column_stack([xy, np.ones(xy.shape[0])]))
        D, ok = derivatives.sample(uv)
        ok &= front & np.all(np.isfinite(J.reshape(-1, 6)), axis=1)
        if int(ok.sum()) < 8:
            return np.zeros(P.shape[0]), ok, params
        Jn = np.nan_to_num(J)
        g = 1.0 / np.sqrt(D[:, 0] ** 2 + D[:, 1] ** 2 + eps * eps)
        # Row i of the linear system: (Ix, Iy) J_xy M_i p + It = 0, weighted like the residual.
        gx = (D[:, 0] * Jn[:, 0, 0] + D[:, 1] * Jn[:, 1, 0]) * g
        gy = (D[:, 0] * Jn[:, 0, 1] + D[:, 1] * Jn[:, 1, 1]) * g
        M = eight_parameter_design(xy).reshape(-1, 2, 8)
        L = gx[:, None] * M[:, 0] + gy[:, None] * M[:, 1]
        rhs = -D[:, 2] * g
        params, *_ = np.linalg.lstsq(L[ok], rhs[ok], rcond=None)
        r = np.where(ok, L @ params - rhs, 0.0)
    return r, ok, params
