"""SO(3) and SE(3): exponential and logarithm maps, Jacobians, conversions, covariance.

Conventions used throughout camlidar
------------------------------------
* ``T_a_b`` is a (4, 4) float64 homogeneous transform mapping a point from frame ``b`` into
  frame ``a``: ``p_a = T_a_b @ p_b``. Compose so the inner frame cancels:
  ``T_a_c = T_a_b @ T_b_c``.
* Tangent vector ``xi = (rho, phi)``: translation part first, then rotation, both (3,).
  ``Exp(xi) = [[Exp_SO3(phi), J_l(phi) @ rho], [0, 1]]``.
* Perturbations are on the left, in frame ``a``: ``T_a_b = Exp(xi) @ T_bar_a_b``; a covariance
  ``cov_a_b`` is the (6, 6) covariance of that ``xi``, in the order (rho, phi).
* ``xyz_rpy = (x, y, z, roll, pitch, yaw)`` in metres and radians, rotation
  ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (extrinsic x-y-z: roll about the fixed x axis first,
  then pitch about fixed y, then yaw about fixed z), translation ``(x, y, z)``. This is the 6-tuple
  of seeds 001/002 and of Smith, Self and Cheeseman's ⊕/⊖ operators.
* Quaternions come in two named orders, ``xyzw`` (scipy, ROS) and ``wxyz`` (Eigen's constructor),
  always unit norm with ``w >= 0`` on output.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from camlidar.errors import InputFormatError

__all__ = [
    "CONVENTION",
    "adjoint",
    "compose",
    "compose_covariance",
    "hat",
    "inverse",
    "inverse_covariance",
    "make_transform",
    "matrix_from_quat_wxyz",
    "matrix_from_quat_xyzw",
    "matrix_from_rotvec",
    "quat_wxyz_from_matrix",
    "quat_xyzw_from_matrix",
    "rotation_angle",
    "rotvec_from_matrix",
    "se3_exp",
    "se3_left_jacobian",
    "se3_left_jacobian_inv",
    "se3_log",
    "se3_log_many",
    "so3_exp",
    "so3_left_jacobian",
    "so3_left_jacobian_inv",
    "so3_log",
    "ssc_inverse",
    "ssc_ominus",
    "ssc_oplus",
    "transform_from_xyz_rpy",
    "transform_points",
    "validate_covariance",
    "validate_transform",
    "vee",
    "xyz_rpy_from_transform",
]

Array = NDArray[np.float64]

CONVENTION = (
    "T maps child-frame points into the parent frame: p_parent = T @ p_child. "
    "covariance: 6x6 over xi = (rho_x, rho_y, rho_z, phi_x, phi_y, phi_z), "
    "left perturbation T = Exp(xi) @ T_mean in the parent frame. "
    "xyz_rpy: metres and radians, R = Rz(yaw) @ Ry(pitch) @ Rx(roll) (extrinsic x-y-z). "
    "quaternion_xyzw: unit quaternion (x, y, z, w) of R."
)

# Below this angle the series expansions are used: (theta - sin theta) / theta^3 and friends
# lose digits to cancellation there, and three series terms are exact to double precision.
_SMALL_ANGLE = 1e-2


def hat(v: ArrayLike) -> Array:
    """Skew-symmetric matrix of a 3-vector: ``hat(a) @ b == cross(a, b)``. (3,) -> (3, 3)."""
    x, y, z = np.asarray(v, dtype=np.float64)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def vee(m: ArrayLike) -> Array:
    """Inverse of :func:`hat` for a (3, 3) skew matrix (the antisymmetric part is used)."""
    a = np.asarray(m, dtype=np.float64)
    return 0.5 * np.array([a[2, 1] - a[1, 2], a[0, 2] - a[2, 0], a[1, 0] - a[0, 1]])


def so3_exp(phi: ArrayLike) -> Array:
    """Rotation matrix of a rotation vector (Rodrigues). (3,) -> (3, 3)."""
    phi = np.asarray(phi, dtype=np.float64)
    theta = float(np.linalg.norm(phi))
    K = hat(phi)
    if theta < _SMALL_ANGLE:
        t2 = theta * theta
        a = 1.0 - t2 / 6.0 + t2 * t2 / 120.0
        b = 0.5 - t2 / 24.0 + t2 * t2 / 720.0
    else:
        a = np.sin(theta) / theta
        b = 2.0 * np.sin(0.5 * theta) ** 2 / (theta * theta)  # = (1 - cos) / theta^2
    return np.eye(3) + a * K + b * (K @ K)


def so3_log(R: ArrayLike) -> Array:
    """Rotation vector of a rotation matrix, with angle in [0, pi]. (3, 3) -> (3,).

    Near pi the axis is taken from the symmetric part of R (via scipy's quaternion path),
    where the antisymmetric part carries no information.
    """
    R = np.asarray(R, dtype=np.float64)
    w = vee(R)  # = sin(theta) * axis
    sin_theta = float(np.linalg.norm(w))
    # atan2 keeps full precision at small angles, where arccos of the trace does not.
    theta = float(np.arctan2(sin_theta, 0.5 * (np.trace(R) - 1.0)))
    if theta < _SMALL_ANGLE:
        t2 = theta * theta
        return w * (1.0 + t2 / 6.0 + 7.0 * t2 * t2 / 360.0)  # theta / sin(theta)
    if np.pi - theta < 1e-3:
        return np.asarray(Rotation.from_matrix(R).as_rotvec(), dtype=np.float64)
    return w * (theta / sin_theta)


def so3_left_jacobian(phi: ArrayLike) -> Array:
    """Left Jacobian of SO(3): ``Exp(phi + d) ~= Exp(J_l(phi) d) Exp(phi)``. (3,) -> (3, 3)."""
    phi = np.asarray(phi, dtype=np.float64)
    theta = float(np.linalg.norm(phi))
    K = hat(phi)
    if theta < _SMALL_ANGLE:
        t2 = theta * theta
        a = 0.5 - t2 / 24.0 + t2 * t2 / 720.0
        b = 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0
    else:
        a = 2.0 * np.sin(0.5 * theta) ** 2 / theta**2
        b = (theta - np.sin(theta)) / theta**3
    return np.eye(3) + a * K + b * (K @ K)


def so3_left_jacobian_inv(phi: ArrayLike) -> Array:
    """Inverse of :func:`so3_left_jacobian`. (3,) -> (3, 3)."""
    phi = np.asarray(phi, dtype=np.float64)
    theta = float(np.linalg.norm(phi))
    K = hat(phi)
    if theta < _SMALL_ANGLE:
        t2 = theta * theta
        c = 1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0
    else:
        half = 0.5 * theta
        c = (1.0 - half / np.tan(half)) / theta**2
    return np.eye(3) - 0.5 * K + c * (K @ K)


def _q_matrix(rho: Array, phi: Array) -> Array:
    """The coupling block Q(rho, phi) of the SE(3) left Jacobian (Barfoot, eq. 7.86)."""
    theta = float(np.linalg.norm(phi))
    P, F = hat(rho), hat(phi)
    PF, FP = P @ F, F @ P
    FPF = F @ PF
    if theta < 5e-2:
        # Taylor coefficients; the closed form divides by theta^5.
        t2 = theta * theta
        c1 = 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0 - t2**3 / 362880.0
        c2 = 1.0 / 24.0 - t2 / 720.0 + t2 * t2 / 40320.0 - t2**3 / 3628800.0
        c3 = 1.0 / 120.0 - t2 / 2520.0 + t2 * t2 / 120960.0 - t2**3 / 7983360.0
    else:
        s, c = np.sin(theta), np.cos(theta)
        c1 = (theta - s) / theta**3
        c2 = (theta * theta + 2.0 * c - 2.0) / (2.0 * theta**4)
        c3 = (2.0 * theta - 3.0 * s + theta * c) / (2.0 * theta**5)
    return (
        0.5 * P
        + c1 * (FP + PF + FPF)
        + c2 * (F @ FP + PF @ F - 3.0 * FPF)
        + c3 * (FPF @ F + F @ FPF)
    )


def se3_exp(xi: ArrayLike) -> Array:
    """Transform of a tangent vector ``xi = (rho, phi)``. (6,) -> (4, 4)."""
    xi = _as_vector(xi, 6, "xi")
    rho, phi = xi[:3], xi[3:]
    T = np.eye(4)
    T[:3, :3] = so3_exp(phi)
    T[:3, 3] = so3_left_jacobian(phi) @ rho
    return T


def se3_log(T: ArrayLike) -> Array:
    """Tangent vector ``(rho, phi)`` of a transform. (4, 4) -> (6,)."""
    T = np.asarray(T, dtype=np.float64)
    phi = so3_log(T[:3, :3])
    rho = so3_left_jacobian_inv(phi) @ T[:3, 3]
    return np.concatenate([rho, phi])


def se3_log_many(T: ArrayLike) -> Array:
    """Tangent vectors ``(rho, phi)`` of a stack of transforms. (M, 4, 4) -> (M, 6).

    The same maps as :func:`se3_log` row by row, vectorised over the stack (agreeing with it
    to rounding, not bit for bit): for checks over many candidates at once, where a Python
    loop over :func:`se3_log` costs tens of microseconds a transform.
    """
    T = np.asarray(T, dtype=np.float64).reshape(-1, 4, 4)
    R, t = T[:, :3, :3], T[:, :3, 3]
    w = 0.5 * np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0],
                        R[:, 1, 0] - R[:, 0, 1]], axis=1)  # sin(theta) * axis
    sin_theta = np.sqrt(np.einsum("ij,ij->i", w, w))
    theta = np.arctan2(sin_theta, 0.5 * (np.trace(R, axis1=1, axis2=2) - 1.0))
    t2 = theta * theta
    small = theta < _SMALL_ANGLE
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(small, 1.0 + t2 / 6.0 + 7.0 * t2 * t2 / 360.0, theta / sin_theta)
    phi = w * f[:, None]
    near_pi = np.pi - theta < 1e-3
    if np.any(near_pi):
        # as so3_log: near pi only the symmetric part of R carries the axis
        phi[near_pi] = Rotation.from_matrix(R[near_pi]).as_rotvec()
        t2 = np.einsum("ij,ij->i", phi, phi)
        theta = np.sqrt(t2)
        small = theta < _SMALL_ANGLE
    half = 0.5 * theta
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.where(small, 1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0,
                     (1.0 - half / np.tan(half)) / t2)
    # so3_left_jacobian_inv(phi) @ t = t - phi x t / 2 + c phi x (phi x t)
    phi_t = _cross_rows(phi, t)
    rho = t - 0.5 * phi_t + c[:, None] * _cross_rows(phi, phi_t)
    return np.concatenate([rho, phi], axis=1)


def _cross_rows(a: Array, b: Array) -> Array:
    """Row-wise cross products of (M, 3) stacks (np.cross costs more than the maths here)."""
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
                     a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)


def se3_left_jacobian(xi: ArrayLike) -> Array:
    """Left Jacobian of SE(3) in (rho, phi) order: ``Exp(xi + d) ~= Exp(J d) Exp(xi)``. (6, 6)."""
    xi = _as_vector(xi, 6, "xi")
    rho, phi = xi[:3], xi[3:]
    J = so3_left_jacobian(phi)
    out = np.zeros((6, 6))
    out[:3, :3] = J
    out[3:, 3:] = J
    out[:3, 3:] = _q_matrix(rho, phi)
    return out


def se3_left_jacobian_inv(xi: ArrayLike) -> Array:
    """Inverse of :func:`se3_left_jacobian`. (6,) -> (6, 6)."""
    xi = _as_vector(xi, 6, "xi")
    rho, phi = xi[:3], xi[3:]
    Jinv = so3_left_jacobian_inv(phi)
    out = np.zeros((6, 6))
    out[:3, :3] = Jinv
    out[3:, 3:] = Jinv
    out[:3, 3:] = -Jinv @ _q_matrix(rho, phi) @ Jinv
    return out


def adjoint(T_a_b: ArrayLike) -> Array:
    """Adjoint of a transform in (rho, phi) order: ``T Exp(d) T^-1 = Exp(Ad(T) d)``. (6, 6)."""
    T = np.asarray(T_a_b, dtype=np.float64)
    R, t = T[:3, :3], T[:3, 3]
    out = np.zeros((6, 6))
    out[:3, :3] = R
    out[3:, 3:] = R
    out[:3, 3:] = hat(t) @ R
    return out


def make_transform(R: ArrayLike, t: ArrayLike) -> Array:
    """4x4 transform from a (3, 3) rotation and a (3,) translation."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(R, dtype=np.float64)
    T[:3, 3] = _as_vector(t, 3, "t")
    return T


def compose(*transforms: ArrayLike) -> Array:
    """Product of transforms, left to right: ``compose(T_a_b, T_b_c) == T_a_c``."""
    out = np.eye(4)
    for T in transforms:
        out = out @ np.asarray(T, dtype=np.float64)
    return out


def inverse(T_a_b: ArrayLike) -> Array:
    """Exact rigid inverse ``T_b_a`` (transpose of the rotation, no general matrix inverse)."""
    T = np.asarray(T_a_b, dtype=np.float64)
    R, t = T[:3, :3], T[:3, 3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ t
    return out


def transform_points(T_a_b: ArrayLike, P_b: ArrayLike) -> Array:
    """Map points from frame b into frame a. (N, 3) -> (N, 3) (any (..., 3)).

    The 3x3 product is written out: numpy's threaded BLAS is many times slower on skinny
    (N, 3) @ (3, 3) products. (N, 3) points take one compiled pass (about 5x the per-column
    numpy expressions, which build temporaries); both give the same bits.
    """
    T = np.asarray(T_a_b, dtype=np.float64)
    P = np.asarray(P_b, dtype=np.float64)
    if P.ndim == 2 and P.shape[1] == 3 and T.shape in ((4, 4), (3, 4)):
        out2 = np.empty(P.shape, dtype=np.float64)
        _transform_kernel(np.ascontiguousarray(T[:3]), np.ascontiguousarray(P), out2)
        return out2
    x, y, z = P[..., 0], P[..., 1], P[..., 2]
    out = np.empty(P.shape, dtype=np.float64)
    for i in range(3):
        out[..., i] = T[i, 0] * x + T[i, 1] * y + T[i, 2] * z + T[i, 3]
    return out


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _transform_kernel(T: Array, P: Array, out: Array) -> None:
    """out[i] = T[:, :3] @ P[i] + T[:, 3] for (3, 4) ``T`` and (N, 3) ``P``, in the order
    of the numpy expressions of :func:`transform_points`."""
    for i in range(P.shape[0]):
        x, y, z = P[i, 0], P[i, 1], P[i, 2]
        for r in range(3):
            out[i, r] = T[r, 0] * x + T[r, 1] * y + T[r, 2] * z + T[r, 3]


def compose_covariance(
    T_a_b: ArrayLike, cov_a_b: ArrayLike | None, cov_b_c: ArrayLike | None
) -> Array:
    """Covariance of ``T_a_c = T_a_b @ T_b_c`` for independent left perturbations.

    ``T_a_c = Exp(d_ab) T_a_b Exp(d_bc) T_b_c = Exp(d_ab + Ad(T_a_b) d_bc) T_a_c`` to first
    order, so ``cov_a_c = cov_a_b + Ad cov_b_c Ad^T``. A ``None`` covariance counts as zero.
    """
    out = np.zeros((6, 6))
    if cov_a_b is not None:
        out += np.asarray(cov_a_b, dtype=np.float64)
    if cov_b_c is not None:
        A = adjoint(T_a_b)
        out += A @ np.asarray(cov_b_c, dtype=np.float64) @ A.T
    return out


def inverse_covariance(T_a_b: ArrayLike, cov_a_b: ArrayLike) -> Array:
    """Covariance of ``T_b_a = inverse(T_a_b)``, left perturbation now in frame b.

    ``(Exp(d) T)^-1 = T^-1 Exp(-d) = Exp(-Ad(T^-1) d) T^-1``.
    """
    A = adjoint(inverse(T_a_b))
    return A @ np.asarray(cov_a_b, dtype=np.float64) @ A.T


def rotation_angle(R: ArrayLike) -> float:
    """Geodesic angle of a rotation matrix in radians, in [0, pi]."""
    R = np.asarray(R, dtype=np.float64)
    return float(np.linalg.norm(so3_log(R)))


# --- conversions -------------------------------------------------------------------------


def matrix_from_rotvec(rotvec: ArrayLike) -> Array:
    """Rotation matrix of a rotation vector (axis times angle, radians)."""
    return so3_exp(rotvec)


def rotvec_from_matrix(R: ArrayLike) -> Array:
    """Rotation vector of a rotation matrix."""
    return so3_log(R)


def matrix_from_quat_xyzw(q: ArrayLike) -> Array:
    """Rotation matrix of a quaternion stored (x, y, z, w); normalised first."""
    q = _as_vector(q, 4, "quaternion_xyzw")
    n = np.linalg.norm(q)
    if not n > 0:
        raise InputFormatError("quaternion_xyzw has zero norm")
    return np.asarray(Rotation.from_quat(q / n).as_matrix(), dtype=np.float64)


def matrix_from_quat_wxyz(q: ArrayLike) -> Array:
    """Rotation matrix of a quaternion stored (w, x, y, z); normalised first."""
    q = _as_vector(q, 4, "quaternion_wxyz")
    return matrix_from_quat_xyzw(np.roll(q, -1))


def quat_xyzw_from_matrix(R: ArrayLike) -> Array:
    """Unit quaternion (x, y, z, w) with w >= 0 of a rotation matrix."""
    q = np.asarray(Rotation.from_matrix(np.asarray(R, dtype=np.float64)).as_quat(), dtype=float)
    return -q if q[3] < 0 else q


def quat_wxyz_from_matrix(R: ArrayLike) -> Array:
    """Unit quaternion (w, x, y, z) with w >= 0 of a rotation matrix."""
    return np.roll(quat_xyzw_from_matrix(R), 1)


def transform_from_xyz_rpy(xyz_rpy: ArrayLike) -> Array:
    """4x4 transform of ``(x, y, z, roll, pitch, yaw)``; see the module docstring."""
    v = _as_vector(xyz_rpy, 6, "xyz_rpy")
    R = Rotation.from_euler("xyz", v[3:]).as_matrix()  # lowercase = extrinsic axes
    return make_transform(R, v[:3])


def xyz_rpy_from_transform(T: ArrayLike) -> Array:
    """``(x, y, z, roll, pitch, yaw)`` of a 4x4 transform; pitch in [-pi/2, pi/2].

    Rebuilding T from the angles is exact to ~1e-15 everywhere, also near pitch = +-90 deg,
    where the usual camera <- lidar rotation sits and where scipy's ``as_euler`` switches to
    its gimbal-lock branch early (errors up to ~2e-7, with a warning). Yaw comes from the
    first column, then roll from what is left after removing yaw and pitch, so roll absorbs
    yaw's rounding; at exact lock only roll -+ yaw is defined, and roll takes up whatever
    yaw the rounding of the first column gives.
    """
    T = np.asarray(T, dtype=np.float64)
    R = T[:3, :3]
    pitch = float(np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0])))
    yaw = float(np.arctan2(R[1, 0], R[0, 0]))
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    M = Ry.T @ (Rz.T @ R)  # = Rx(roll) up to rounding
    roll = float(np.arctan2(M[2, 1], M[1, 1]))
    return np.concatenate([T[:3, 3], [roll, pitch, yaw]])


# --- Smith–Self–Cheeseman operators on the 6-tuple -------------------------------------


def ssc_oplus(x_i_j: ArrayLike, x_j_k: ArrayLike) -> Array:
    """Head-to-tail composition ``x_i_k = x_i_j ⊕ x_j_k`` of 6-tuples (x, y, z, r, p, y)."""
    T = transform_from_xyz_rpy(x_i_j) @ transform_from_xyz_rpy(x_j_k)
    return xyz_rpy_from_transform(T)


def ssc_inverse(x_i_j: ArrayLike) -> Array:
    """Unary ⊖: ``x_j_i = ⊖ x_i_j``."""
    return xyz_rpy_from_transform(inverse(transform_from_xyz_rpy(x_i_j)))


def ssc_ominus(x_a: ArrayLike, x_b: ArrayLike) -> Array:
    """Binary ⊖: ``x_a ⊖ x_b = (⊖ x_b) ⊕ x_a``, the pose of a relative to b (zero iff equal)."""
    return ssc_oplus(ssc_inverse(x_b), x_a)


# --- validation --------------------------------------------------------------------------


def validate_transform(T: ArrayLike, name: str = "T", tol: float = 1e-6) -> Array:
    """Return T as a (4, 4) float64 array or raise :class:`InputFormatError` naming ``name``.

    Checks shape, finiteness, the last row, orthonormality and det(R) = +1 to ``tol``.
    """
    try:
        A = np.asarray(T, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputFormatError(f"{name}: not a numeric 4x4 matrix ({exc})") from None
    if A.shape != (4, 4):
        raise InputFormatError(f"{name}: expected shape (4, 4), got {A.shape}")
    if not np.all(np.isfinite(A)):
        raise InputFormatError(f"{name}: contains NaN or infinity")
    if np.max(np.abs(A[3] - [0.0, 0.0, 0.0, 1.0])) > tol:
        raise InputFormatError(f"{name}: last row must be [0, 0, 0, 1]")
    R = A[:3, :3]
    if np.max(np.abs(R.T @ R - np.eye(3))) > tol or np.linalg.det(R) < 0:
        raise InputFormatError(f"{name}: rotation block is not a proper orthonormal matrix")
    return A


def validate_covariance(cov: ArrayLike, name: str = "covariance") -> Array:
    """Return a (6, 6) symmetric positive semi-definite float64 array or raise."""
    try:
        C = np.asarray(cov, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputFormatError(f"{name}: not a numeric 6x6 matrix ({exc})") from None
    if C.shape != (6, 6):
        raise InputFormatError(f"{name}: expected shape (6, 6), got {C.shape}")
    if not np.all(np.isfinite(C)):
        raise InputFormatError(f"{name}: contains NaN or infinity")
    scale = max(float(np.max(np.abs(C))), 1e-300)
    if np.max(np.abs(C - C.T)) > 1e-9 * scale:
        raise InputFormatError(f"{name}: not symmetric")
    if np.min(np.linalg.eigvalsh(C)) < -1e-9 * scale:
        raise InputFormatError(f"{name}: not positive semi-definite")
    return C


def _as_vector(v: ArrayLike, n: int, name: str) -> Array:
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    if a.shape != (n,):
        raise InputFormatError(f"{name}: expected {n} numbers, got {a.size}")
    return a
