"""Camera models: OpenCV pinhole with radial-tangential distortion, and OpenCV fisheye.

Conventions
-----------
* Points ``P_cam`` are (N, 3) float64 in the camera optical frame (x right, y down, z forward),
  metres. Any leading shape ``(..., 3)`` works; outputs keep it.
* Pixels ``uv`` are (N, 2) float64 ``(u, v)`` = (column, row) in OpenCV's convention.
* ``K = [[fx, s, cx], [0, fy, cy], [0, 0, 1]]``, so ``u = fx * x + s * y + cx`` and
  ``v = fy * y + cy`` for the distorted normalised coordinates ``(x, y)``. OpenCV's
  ``cv2.projectPoints`` ignores the skew ``s`` (``K[0, 1]``); ``cv2.fisheye`` takes it as
  ``alpha = s / fx``. With ``s = 0`` both models agree with OpenCV to rounding.
* Every model has a *domain*: the set of rays on which its projection is one-to-one.
  Outside it :meth:`project` returns NaN, so points outside the field of view can never fold
  back into the image through the distortion polynomial (a classic source of lidar points
  painted onto the wrong pixels). ``in_domain(P_cam)`` tells which points are inside.

  - pinhole: ``z > 0`` and undistorted radius ``hypot(x/z, y/z) < max_radius``, where
    ``max_radius`` is where the radial map ``r -> r * radial(r^2)`` stops increasing (``inf``
    when it never does up to 89.9 deg off axis). The tangential terms are not part of this
    test; they are small for real lenses.
  - fisheye: incidence angle ``theta = atan2(hypot(x, y), z) < max_theta``, where
    ``max_theta <= pi`` is where ``theta_d(theta)`` stops increasing. The equidistant model is
    defined past 90 deg, so points with ``z <= 0`` project when ``theta < max_theta``
    (OpenCV's ``cv2.fisheye`` uses ``atan(r)`` instead and mirrors such points; we do not).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from camlidar.errors import InputFormatError

__all__ = [
    "CameraModel",
    "FisheyeCamera",
    "PinholeCamera",
    "camera_from_dict",
    "camera_to_dict",
]

Array = NDArray[np.float64]

# Newton's method converges quadratically; these caps only matter for points with no preimage.
_MAX_NEWTON = 30
_MAX_BRACKET = 200
# A point whose undistortion residual stays above this (pixels) did not converge: NaN.
_UNPROJECT_TOL_PX = 1e-8


@runtime_checkable
class CameraModel(Protocol):
    """What every camera model offers; arrays are in the camera optical frame / pixels."""

    @property
    def K(self) -> Array:
        """(3, 3) intrinsic matrix."""
        ...

    @property
    def width(self) -> int:
        """Image width in pixels."""
        ...

    @property
    def height(self) -> int:
        """Image height in pixels."""
        ...

    @property
    def frame(self) -> str:
        """Name of the camera optical frame."""
        ...

    def project(self, P_cam: ArrayLike) -> Array:
        """(N, 3) points in the camera frame -> (N, 2) pixels, NaN outside the domain."""
        ...

    def project_with_jacobian(self, P_cam: ArrayLike) -> tuple[Array, Array]:
        """(N, 3) points -> ((N, 2) pixels, (N, 2, 3) d uv / d P_cam)."""
        ...

    def unproject(self, uv: ArrayLike) -> Array:
        """(N, 2) pixels -> (N, 3) unit rays in the camera frame, NaN where no preimage."""
        ...

    def in_front(self, P_cam: ArrayLike) -> NDArray[np.bool_]:
        """(N, 3) points -> (N,) True where z > 0."""
        ...

    def in_domain(self, P_cam: ArrayLike) -> NDArray[np.bool_]:
        """(N, 3) points -> (N,) True where :meth:`project` is finite."""
        ...

    def visible(self, uv: ArrayLike) -> NDArray[np.bool_]:
        """(N, 2) pixels -> (N,) True inside [0, width) x [0, height)."""
        ...


# --- shared helpers ----------------------------------------------------------------------


def _points(P: ArrayLike, name: str = "P_cam") -> Array:
    a = np.asarray(P, dtype=np.float64)
    if a.ndim < 1 or a.shape[-1] != 3:
        raise InputFormatError(f"{name}: expected shape (N, 3), got {a.shape}")
    return a


def _pixels(uv: ArrayLike) -> Array:
    a = np.asarray(uv, dtype=np.float64)
    if a.ndim < 1 or a.shape[-1] != 2:
        raise InputFormatError(f"uv: expected shape (N, 2), got {a.shape}")
    return a


def _check_size(value: Any, name: str) -> int:
    """A positive integer pixel count (YAML may hand us 640.0; bools are rejected)."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise InputFormatError(f"camera {name}: expected a positive integer, got {value!r}")
    if not math.isfinite(float(value)) or float(value) != int(value) or int(value) <= 0:
        raise InputFormatError(f"camera {name}: expected a positive integer, got {value!r}")
    return int(value)


def _check_K(K: ArrayLike) -> Array:
    try:
        A = np.array(K, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputFormatError(f"camera K: not a numeric 3x3 matrix ({exc})") from None
    if A.shape != (3, 3):
        raise InputFormatError(f"camera K: expected shape (3, 3), got {A.shape}")
    if not np.all(np.isfinite(A)):
        raise InputFormatError("camera K: contains NaN or infinity")
    if not (A[0, 0] > 0 and A[1, 1] > 0):
        raise InputFormatError(
            f"camera K: focal lengths must be positive, got fx={A[0, 0]}, fy={A[1, 1]}"
        )
    if max(abs(A[1, 0]), abs(A[2, 0]), abs(A[2, 1]), abs(A[2, 2] - 1.0)) > 1e-12:
        raise InputFormatError("camera K: must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]]")
    A[1, 0] = A[2, 0] = A[2, 1] = 0.0
    A[2, 2] = 1.0
    A.setflags(write=False)
    return A


def _check_dist(dist: ArrayLike, allowed: tuple[int, ...]) -> Array:
    try:
        d = np.array(dist, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InputFormatError(f"camera dist: not a list of numbers ({exc})") from None
    if d.size not in allowed:
        want = ", ".join(str(n) for n in allowed)
        raise InputFormatError(f"camera dist: expected {want} coefficients, got {d.size}")
    if not np.all(np.isfinite(d)):
        raise InputFormatError("camera dist: contains NaN or infinity")
    d.setflags(write=False)
    return d


def _check_frame(frame: Any) -> None:
    if not isinstance(frame, str) or not frame:
        raise InputFormatError(f"camera frame: expected a non-empty string, got {frame!r}")


def _first_fold(dg: Callable[[Array], Array], grid: Array) -> float:
    """Smallest grid abscissa where ``dg`` stops being positive, refined by bisection; inf if none.

    ``dg`` is the derivative of a map that starts increasing at ``grid[0]``; NaN (a pole of a
    rational model) counts as not positive.
    """
    with np.errstate(all="ignore"):
        ok = dg(grid) > 0
    bad = np.flatnonzero(~ok)
    if bad.size == 0:
        return math.inf
    k = int(bad[0])
    lo, hi = float(grid[k - 1]), float(grid[k])
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        with np.errstate(all="ignore"):
            good = bool(dg(np.array([mid]))[0] > 0)
        if good:
            lo = mid
        else:
            hi = mid
    return lo


def _solve_increasing(
    f: Callable[[Array], tuple[Array, Array]], target: Array, hi: Array
) -> Array:
    """Solve ``g(x) = target`` for x in [0, hi] with g increasing and g(0) = 0, elementwise.

    ``f(x)`` returns ``(g(x), g'(x))``. Safeguarded Newton: a step that leaves the bracket is
    replaced by bisection, so every target in [0, g(hi)] converges. The caller checks residuals.
    """
    lo = np.zeros_like(target)
    hi = np.array(hi, dtype=np.float64, copy=True)
    x = np.clip(target, lo, hi)  # g(x) ~ x near 0 for every model here
    for _ in range(_MAX_BRACKET):
        g, dg = f(x)
        r = g - target
        lo = np.where(r <= 0, x, lo)
        hi = np.where(r >= 0, x, hi)
        with np.errstate(all="ignore"):
            step = r / dg
        x_new = x - step
        bisect = ~((x_new > lo) & (x_new < hi)) | ~np.isfinite(x_new)
        x_new = np.where(bisect, 0.5 * (lo + hi), x_new)
        done = np.abs(x_new - x) <= 1e-15 * np.maximum(np.abs(x), 1e-300)
        x = x_new
        if np.all(done | ~np.isfinite(target)):
            break
    return x


def _visible(uv: ArrayLike, width: int, height: int) -> NDArray[np.bool_]:
    a = _pixels(uv)
    u, v = a[..., 0], a[..., 1]
    # NaN compares False, so points outside the domain are never visible.
    return (u >= 0) & (u < width) & (v >= 0) & (v < height)


def _apply_K(K: Array, x: Array, y: Array) -> Array:
    out = np.empty((*x.shape, 2), dtype=np.float64)
    out[..., 0] = K[0, 0] * x + K[0, 1] * y + K[0, 2]
    out[..., 1] = K[1, 1] * y + K[1, 2]
    return out


def _invert_K(K: Array, uv: Array) -> tuple[Array, Array]:
    y = (uv[..., 1] - K[1, 2]) / K[1, 1]
    x = (uv[..., 0] - K[0, 2] - K[0, 1] * y) / K[0, 0]
    return x, y


def _eq_arrays(a: Any, b: Any, names: tuple[str, ...]) -> bool:
    return all(np.array_equal(getattr(a, n), getattr(b, n)) for n in names)


# --- pinhole + radial-tangential -------------------------------------------------------


def _radtan(
    d: Array, x: Array, y: Array, jac: bool
) -> tuple[Array, Array, tuple[Array, Array, Array] | None]:
    """Distort normalised (x, y); optionally the symmetric 2x2 Jacobian (j_xx, j_xy, j_yy)."""
    if not jac and not np.any(d):
        # No distortion: the polynomial below would give x and y back (to the sign of a
        # zero), at a dozen array passes per call; rolling-shutter rows take this per point.
        return x, y, None
    k1, k2, p1, p2, k3, k4, k5, k6 = (float(c) for c in d)
    x2, y2, xy = x * x, y * y, x * y
    r2 = x2 + y2
    a = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    b = 1.0 + r2 * (k4 + r2 * (k5 + r2 * k6))
    radial = a / b
    xd = x * radial + 2.0 * p1 * xy + p2 * (r2 + 2.0 * x2)
    yd = y * radial + p1 * (r2 + 2.0 * y2) + 2.0 * p2 * xy
    if not jac:
        return xd, yd, None
    da = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
    db = k4 + r2 * (2.0 * k5 + 3.0 * k6 * r2)
    D = (da * b - a * db) / (b * b)  # d radial / d r^2
    j_xx = radial + 2.0 * x2 * D + 2.0 * p1 * y + 6.0 * p2 * x
    j_xy = 2.0 * xy * D + 2.0 * p1 * x + 2.0 * p2 * y
    j_yy = radial + 2.0 * y2 * D + 6.0 * p1 * y + 2.0 * p2 * x
    return xd, yd, (j_xx, j_xy, j_yy)


def _radial_map(d: Array, r: Array) -> tuple[Array, Array]:
    """``g(r) = r * radial(r^2)`` and ``g'(r)`` of the radial part of the pinhole model."""
    k1, k2, _, _, k3, k4, k5, k6 = (float(c) for c in d)
    r2 = r * r
    a = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    b = 1.0 + r2 * (k4 + r2 * (k5 + r2 * k6))
    da = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
    db = k4 + r2 * (2.0 * k5 + 3.0 * k6 * r2)
    radial = a / b
    # A pole of the rational denominator ends the domain too.
    dg = np.where(b > 0, radial + 2.0 * r2 * (da * b - a * db) / (b * b), np.nan)
    return r * radial, dg


class _CameraBase:
    """What the pinhole and fisheye models share: validation, K accessors, image bounds."""

    # Declared for the type checker; the dataclass subclasses hold the fields.
    K: Array
    dist: Array
    width: int
    height: int
    frame: str

    def _validate(self, dist_sizes: tuple[int, ...]) -> Array:
        """Check and normalise K, dist, width, height, frame in place; return the dist array."""
        object.__setattr__(self, "K", _check_K(self.K))
        dist = _check_dist(self.dist, dist_sizes)
        object.__setattr__(self, "dist", dist)
        object.__setattr__(self, "width", _check_size(self.width, "width"))
        object.__setattr__(self, "height", _check_size(self.height, "height"))
        _check_frame(self.frame)
        return dist

    @property
    def fx(self) -> float:
        """Horizontal focal length in pixels."""
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        """Vertical focal length in pixels."""
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        """Principal point column in pixels."""
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        """Principal point row in pixels."""
        return float(self.K[1, 2])

    def in_front(self, P_cam: ArrayLike) -> NDArray[np.bool_]:
        """(N, 3) points in the camera frame -> (N,) True where z > 0."""
        P = _points(P_cam)
        return np.asarray(P[..., 2] > 0)

    def visible(self, uv: ArrayLike) -> NDArray[np.bool_]:
        """(N, 2) pixels -> (N,) True inside [0, width) x [0, height); NaN is not visible."""
        return _visible(uv, self.width, self.height)

    def _same_as(self, other: _CameraBase) -> bool:
        return (
            (self.width, self.height, self.frame) == (other.width, other.height, other.frame)
            and _eq_arrays(self, other, ("K", "dist"))
        )


@dataclass(frozen=True, eq=False)
class PinholeCamera(_CameraBase):
    """OpenCV pinhole camera with radial-tangential (optionally rational) distortion.

    Attributes:
        K: (3, 3) intrinsics ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` in pixels.
        dist: (4,), (5,) or (8,) OpenCV coefficients ``k1, k2, p1, p2[, k3[, k4, k5, k6]]``;
            missing ones are zero. ``k4..k6`` form the rational model's denominator.
        width: image width in pixels.
        height: image height in pixels.
        frame: name of the camera optical frame.
        max_radius: undistorted normalised radius where the projection stops being one-to-one
            (derived; ``inf`` when it never does). See the module docstring.
    """

    K: Array
    dist: Array
    width: int
    height: int
    frame: str = "cam0"
    max_radius: float = field(init=False, repr=False)
    _d8: Array = field(init=False, repr=False)

    def __post_init__(self) -> None:
        dist = self._validate((4, 5, 8))
        d8 = np.zeros(8)
        d8[: dist.size] = dist
        d8.setflags(write=False)
        object.__setattr__(self, "_d8", d8)
        # Search in angle so the grid reaches ~89.9 deg (r ~ 600) without millions of samples.
        grid = np.tan(np.linspace(0.0, 0.5 * np.pi - 1e-3, 20001))
        object.__setattr__(
            self, "max_radius", _first_fold(lambda r: _radial_map(d8, r)[1], grid)
        )

    @classmethod
    def from_fov(
        cls, width: int, height: int, hfov_deg: float, frame: str = "cam0"
    ) -> PinholeCamera:
        """Distortion-free camera with square pixels whose image [0, width) spans ``hfov_deg``.

        The principal point is the image centre ``(width / 2, height / 2)``.
        """
        if not 0.0 < hfov_deg < 180.0:
            raise InputFormatError(f"camera hfov_deg: must be in (0, 180), got {hfov_deg}")
        w, h = _check_size(width, "width"), _check_size(height, "height")
        f = 0.5 * w / math.tan(0.5 * math.radians(hfov_deg))
        K = np.array([[f, 0.0, 0.5 * w], [0.0, f, 0.5 * h], [0.0, 0.0, 1.0]])
        return cls(K, np.zeros(5), w, h, frame)

    def in_domain(self, P_cam: ArrayLike) -> NDArray[np.bool_]:
        """(N, 3) points -> (N,) True where z > 0 and the radius is below ``max_radius``."""
        P = _points(P_cam)
        return self._domain(P[..., 0], P[..., 1], P[..., 2])

    def _domain(self, X: Array, Y: Array, Z: Array) -> NDArray[np.bool_]:
        with np.errstate(all="ignore"):
            # Squared comparison scaled by z^2 avoids dividing by z for z <= 0.
            ok = (Z > 0) & (X * X + Y * Y < (self.max_radius**2) * (Z * Z))
        return np.asarray(ok)

    def project(self, P_cam: ArrayLike) -> Array:
        """Pixels of points in the camera frame: (N, 3) -> (N, 2); NaN outside the domain.

        Points with z <= 0 (or beyond ``max_radius``) give NaN rows, never a warning.
        """
        P = _points(P_cam)
        X, Y, Z = P[..., 0], P[..., 1], P[..., 2]
        ok = self._domain(X, Y, Z)
        with np.errstate(all="ignore"):
            iz = np.where(ok, 1.0 / Z, np.nan)
            xd, yd, _ = _radtan(self._d8, X * iz, Y * iz, jac=False)
        return _apply_K(self.K, xd, yd)

    def project_with_jacobian(self, P_cam: ArrayLike) -> tuple[Array, Array]:
        """Pixels and their Jacobian: (N, 3) -> ((N, 2) uv, (N, 2, 3) d uv / d P_cam).

        Rows outside the domain are NaN in both outputs.
        """
        P = _points(P_cam)
        X, Y, Z = P[..., 0], P[..., 1], P[..., 2]
        ok = self._domain(X, Y, Z)
        K = self.K
        with np.errstate(all="ignore"):
            iz = np.where(ok, 1.0 / Z, np.nan)
            x, y = X * iz, Y * iz
            xd, yd, j = _radtan(self._d8, x, y, jac=True)
        assert j is not None
        j_xx, j_xy, j_yy = j
        # d uv / d (x, y) = K[:2, :2] @ J_dist, then chain with d (x, y) / d P.
        a00 = K[0, 0] * j_xx + K[0, 1] * j_xy
        a01 = K[0, 0] * j_xy + K[0, 1] * j_yy
        a10 = K[1, 1] * j_xy
        a11 = K[1, 1] * j_yy
        J = np.empty((*X.shape, 2, 3), dtype=np.float64)
        J[..., 0, 0] = a00 * iz
        J[..., 0, 1] = a01 * iz
        J[..., 0, 2] = -(a00 * x + a01 * y) * iz
        J[..., 1, 0] = a10 * iz
        J[..., 1, 1] = a11 * iz
        J[..., 1, 2] = -(a10 * x + a11 * y) * iz
        return _apply_K(K, xd, yd), J

    def unproject(self, uv: ArrayLike) -> Array:
        """Unit rays of pixels: (N, 2) -> (N, 3) in the camera frame (z > 0).

        Undistortion: a bracketed 1D solve of the radial part gives the start, then Newton on
        the full 2D model runs to machine precision. Pixels with no preimage inside the domain
        (or NaN input) give NaN rays.
        """
        a = _pixels(uv)
        xd, yd = _invert_K(self.K, a)
        d8 = self._d8
        # Start: invert the radial map alone along the distorted direction.
        rd = np.hypot(xd, yd)
        r_hi = min(self.max_radius, 1e3)
        r = _solve_increasing(lambda t: _radial_map(d8, t), rd, np.full_like(rd, r_hi))
        with np.errstate(all="ignore"):
            scale = np.where(rd > 0, r / rd, 1.0)
        xf, yf = (xd * scale).reshape(-1), (yd * scale).reshape(-1)
        txd, tyd = xd.reshape(-1), yd.reshape(-1)
        # Newton on the points still moving only. Convergence is quadratic, so once a step is
        # below 1e-12 the point is at machine precision after taking it.
        active = np.flatnonzero(np.isfinite(xf) & np.isfinite(yf))
        for _ in range(_MAX_NEWTON):
            if active.size == 0:
                break
            xa, ya = xf[active], yf[active]
            with np.errstate(all="ignore"):
                px, py, j = _radtan(d8, xa, ya, jac=True)
                assert j is not None
                j_xx, j_xy, j_yy = j
                ex, ey = txd[active] - px, tyd[active] - py
                det = j_xx * j_yy - j_xy * j_xy
                dx = (j_yy * ex - j_xy * ey) / det
                dy = (j_xx * ey - j_xy * ex) / det
            xf[active], yf[active] = xa + dx, ya + dy
            moving = np.abs(dx) + np.abs(dy) > 1e-12 * (1.0 + np.abs(xa) + np.abs(ya))
            active = active[moving]  # NaN steps drop out too; the residual test rejects them
        x, y = xf.reshape(xd.shape), yf.reshape(yd.shape)
        with np.errstate(all="ignore"):
            px, py, j = _radtan(d8, x, y, jac=True)
            assert j is not None
            res_px = np.maximum(np.abs(px - xd) * self.fx, np.abs(py - yd) * self.fy)
            det = j[0] * j[2] - j[1] * j[1]
            # det <= 0: the solution lies past a fold, where the model is not one-to-one.
            good = (res_px <= _UNPROJECT_TOL_PX) & (det > 0) & (x * x + y * y < self.max_radius**2)
            n = np.sqrt(x * x + y * y + 1.0)
        out = np.empty((*x.shape, 3), dtype=np.float64)
        out[..., 0] = x / n
        out[..., 1] = y / n
        out[..., 2] = 1.0 / n
        out[~good] = np.nan
        return out

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, PinholeCamera):
            return NotImplemented
        return self._same_as(other)

    __hash__ = None  # type: ignore[assignment]


# --- fisheye (equidistant) --------------------------------------------------------------


def _theta_d(k: Array, theta: Array) -> tuple[Array, Array]:
    """``theta_d = theta (1 + k1 t^2 + k2 t^4 + k3 t^6 + k4 t^8)`` and its derivative."""
    k1, k2, k3, k4 = (float(c) for c in k)
    t2 = theta * theta
    poly = 1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)))
    dpoly = 1.0 + t2 * (3.0 * k1 + t2 * (5.0 * k2 + t2 * (7.0 * k3 + t2 * 9.0 * k4)))
    return theta * poly, dpoly


@dataclass(frozen=True, eq=False)
class FisheyeCamera(_CameraBase):
    """OpenCV fisheye camera (``cv2.fisheye``): equidistant projection with k1..k4.

    ``theta = atan2(hypot(X, Y), Z)``, ``theta_d = theta (1 + k1 theta^2 + ... + k4 theta^8)``,
    ``(x, y) = theta_d * (X, Y) / hypot(X, Y)``, then ``uv = K (x, y, 1)``.

    Attributes:
        K: (3, 3) intrinsics ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` in pixels
            (``s = alpha * fx`` in OpenCV's fisheye notation).
        dist: (4,) coefficients ``k1, k2, k3, k4``.
        width: image width in pixels.
        height: image height in pixels.
        frame: name of the camera optical frame.
        max_theta: incidence angle in radians (<= pi) where ``theta_d`` stops increasing
            (derived). Rays at or beyond it project to NaN; see the module docstring.
    """

    K: Array
    dist: Array
    width: int
    height: int
    frame: str = "cam0"
    max_theta: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        dist = self._validate((4,))
        grid = np.linspace(0.0, np.pi, 20001)
        object.__setattr__(
            self, "max_theta", min(_first_fold(lambda t: _theta_d(dist, t)[1], grid), np.pi)
        )

    def in_domain(self, P_cam: ArrayLike) -> NDArray[np.bool_]:
        """(N, 3) points -> (N,) True where the incidence angle is below ``max_theta``.

        The centre of projection (0, 0, 0) is outside.
        """
        P = _points(P_cam)
        rho = np.hypot(P[..., 0], P[..., 1])
        theta = np.arctan2(rho, P[..., 2])
        return np.asarray((theta < self.max_theta) & ((rho > 0) | (P[..., 2] != 0)))

    def _normalised(self, P: Array, jac: bool) -> tuple[Array, Array, Array | None]:
        """Distorted normalised (x, y) of (N, 3) points and optionally d (x, y) / d P (N, 2, 3)."""
        X, Y, Z = P[..., 0], P[..., 1], P[..., 2]
        rho = np.hypot(X, Y)
        theta = np.arctan2(rho, Z)
        td, dtd = _theta_d(self.dist, theta)
        R = np.sqrt(rho * rho + Z * Z)
        # theta < max_theta also drops the pole straight behind (theta = pi) and NaN; the
        # centre of projection has no direction at all.
        ok = (theta < self.max_theta) & (R > 0)
        on_axis = rho == 0
        with np.errstate(all="ignore"):
            # s = theta_d / rho -> 1 / Z on the optical axis.
            s = np.where(on_axis, 1.0 / Z, td / np.where(on_axis, 1.0, rho))
            s = np.where(ok, s, np.nan)
            x, y = s * X, s * Y
        if not jac:
            return x, y, None
        k1, k2 = float(self.dist[0]), float(self.dist[1])
        with np.errstate(all="ignore"):
            sin_t, cos_t = rho / R, Z / R
            # H = (theta_d' cos - theta_d / sin) / sin^2: a 0/0 near the axis, so use its
            # series there (error O(theta^4)).
            H_full = (dtd * cos_t - td / sin_t) / (sin_t * sin_t)
            H_series = (2.0 * k1 - 2.0 / 3.0) + (4.0 * k2 - k1 - 0.2) * theta * theta
            H = np.where(theta < 1e-4, H_series, H_full)
            R3 = R * R * R
            hxx, hxy, hyy = X * X * H / R3, X * Y * H / R3, Y * Y * H / R3
            dz = -dtd / (R * R)
            J = np.empty((*X.shape, 2, 3), dtype=np.float64)
            J[..., 0, 0] = s + hxx
            J[..., 0, 1] = hxy
            J[..., 0, 2] = X * dz
            J[..., 1, 0] = hxy
            J[..., 1, 1] = s + hyy
            J[..., 1, 2] = Y * dz
        J[~ok] = np.nan
        return x, y, J

    def project(self, P_cam: ArrayLike) -> Array:
        """Pixels of points in the camera frame: (N, 3) -> (N, 2); NaN outside the domain.

        Points with z <= 0 project normally while their incidence angle is below
        ``max_theta``; beyond it (and at the origin) the row is NaN.
        """
        x, y, _ = self._normalised(_points(P_cam), jac=False)
        return _apply_K(self.K, x, y)

    def project_with_jacobian(self, P_cam: ArrayLike) -> tuple[Array, Array]:
        """Pixels and their Jacobian: (N, 3) -> ((N, 2) uv, (N, 2, 3) d uv / d P_cam)."""
        x, y, Jn = self._normalised(_points(P_cam), jac=True)
        assert Jn is not None
        K = self.K
        J = np.empty_like(Jn)
        J[..., 0, :] = K[0, 0] * Jn[..., 0, :] + K[0, 1] * Jn[..., 1, :]
        J[..., 1, :] = K[1, 1] * Jn[..., 1, :]
        return _apply_K(K, x, y), J

    def unproject(self, uv: ArrayLike) -> Array:
        """Unit rays of pixels: (N, 2) -> (N, 3) in the camera frame (z may be <= 0).

        ``theta`` is found by safeguarded Newton on the increasing ``theta_d(theta)`` over
        [0, max_theta]; pixels whose ``theta_d`` lies beyond the model's reach give NaN.
        """
        a = _pixels(uv)
        x, y = _invert_K(self.K, a)
        td = np.hypot(x, y)
        hi = np.full_like(td, self.max_theta)
        theta = _solve_increasing(lambda t: _theta_d(self.dist, t), td, hi)
        with np.errstate(all="ignore"):
            resid = np.abs(_theta_d(self.dist, theta)[0] - td)
            good = (resid * max(self.fx, self.fy) <= _UNPROJECT_TOL_PX) & (theta < self.max_theta)
            scale = np.where(td > 0, np.sin(theta) / np.where(td > 0, td, 1.0), 0.0)
        out = np.empty((*td.shape, 3), dtype=np.float64)
        out[..., 0] = x * scale
        out[..., 1] = y * scale
        out[..., 2] = np.cos(theta)
        out[~good] = np.nan
        return out

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, FisheyeCamera):
            return NotImplemented
        return self._same_as(other)

    __hash__ = None  # type: ignore[assignment]


# --- plain-dict (YAML) form -------------------------------------------------------------

_MODELS: dict[str, type[PinholeCamera] | type[FisheyeCamera]] = {
    "pinhole": PinholeCamera,
    "fisheye": FisheyeCamera,
}
_KEYS = {"model", "width", "height", "K", "dist", "frame"}


def camera_to_dict(cam: CameraModel) -> dict[str, Any]:
    """Plain YAML-able dict of a camera: ``{model, width, height, K, dist, frame}``."""
    if isinstance(cam, PinholeCamera):
        model = "pinhole"
    elif isinstance(cam, FisheyeCamera):
        model = "fisheye"
    else:
        raise InputFormatError(f"camera: no dict form for {type(cam).__name__}")
    return {
        "model": model,
        "width": int(cam.width),
        "height": int(cam.height),
        "K": [[float(v) for v in row] for row in cam.K],
        "dist": [float(v) for v in cam.dist],
        "frame": cam.frame,
    }


def camera_from_dict(d: Mapping[str, Any]) -> PinholeCamera | FisheyeCamera:
    """Camera from the dict of :func:`camera_to_dict`; raises InputFormatError naming the field.

    ``frame`` is optional (default ``cam0``); unknown keys are rejected so typos do not pass
    silently.
    """
    if not isinstance(d, Mapping):
        raise InputFormatError(f"camera: expected a mapping, got {type(d).__name__}")
    unknown = set(d) - _KEYS
    if unknown:
        raise InputFormatError(f"camera: unknown field(s) {sorted(map(str, unknown))}")
    for key in ("model", "width", "height", "K", "dist"):
        if key not in d:
            raise InputFormatError(f"camera {key}: missing")
    model = d["model"]
    if model not in _MODELS:
        raise InputFormatError(f"camera model: expected 'pinhole' or 'fisheye', got {model!r}")
    return _MODELS[model](d["K"], d["dist"], d["width"], d["height"], d.get("frame", "cam0"))
