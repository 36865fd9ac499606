"""SE(3) group axioms, exp/log round trips, Jacobians against finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from camlidar.errors import InputFormatError
from camlidar.geometry import se3

finite = st.floats(-3.0, 3.0, allow_nan=False)
vec3 = st.tuples(finite, finite, finite).map(np.array)
angle = st.floats(0.0, np.pi - 1e-6)


@st.composite
def rotvecs(draw: st.DrawFn) -> np.ndarray:
    axis = draw(vec3)
    if np.linalg.norm(axis) < 1e-3:
        axis = np.array([0.0, 0.0, 1.0])
    scale = draw(st.sampled_from([1e-12, 1e-8, 1e-5, 1e-3, 0.3, 1.0, 3.0, np.pi - 1e-7]))
    return axis / np.linalg.norm(axis) * scale * draw(st.floats(0.5, 1.0))


@st.composite
def transforms(draw: st.DrawFn) -> np.ndarray:
    return se3.make_transform(se3.so3_exp(draw(rotvecs())), draw(vec3))


@settings(max_examples=60, deadline=None)
@given(transforms(), transforms(), transforms())
def test_group_axioms(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> None:
    np.testing.assert_allclose(se3.compose(se3.compose(A, B), C), se3.compose(A, se3.compose(B, C)),
                               atol=1e-12)
    np.testing.assert_allclose(se3.compose(A, se3.inverse(A)), np.eye(4), atol=1e-12)
    np.testing.assert_allclose(se3.compose(np.eye(4), A), A, atol=0)
    np.testing.assert_allclose(se3.inverse(se3.compose(A, B)),
                               se3.compose(se3.inverse(B), se3.inverse(A)), atol=1e-12)


@settings(max_examples=80, deadline=None)
@given(rotvecs(), vec3)
def test_exp_log_round_trip(phi: np.ndarray, rho: np.ndarray) -> None:
    xi = np.concatenate([rho, phi])
    back = se3.se3_log(se3.se3_exp(xi))
    np.testing.assert_allclose(back, xi, atol=1e-9 * max(1.0, np.linalg.norm(rho)))
    R = se3.so3_exp(phi)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
    # scipy is the independent reference for Rodrigues
    np.testing.assert_allclose(R, Rotation.from_rotvec(phi).as_matrix(), atol=1e-14)


@settings(max_examples=40, deadline=None)
@given(st.lists(transforms(), min_size=1, max_size=6))
def test_log_many_is_log_row_by_row(Ts: list[np.ndarray]) -> None:
    # every angle regime in one stack: series, closed form and the near-pi branch together
    near_pi = se3.make_transform(se3.so3_exp([0.0, 0.0, np.pi - 1e-9]), [1.0, -2.0, 0.5])
    stack = np.stack([*Ts, np.eye(4), near_pi])
    many = se3.se3_log_many(stack)
    assert many.shape == (len(stack), 6)
    for T, xi in zip(stack, many, strict=True):
        np.testing.assert_allclose(xi, se3.se3_log(T), rtol=0,
                                   atol=1e-12 * max(1.0, float(np.linalg.norm(T[:3, 3]))))


def test_log_near_pi_keeps_axis() -> None:
    axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    for eps in (1e-12, 1e-9, 1e-6, 1e-4):
        phi = axis * (np.pi - eps)
        back = se3.so3_log(se3.so3_exp(phi))
        assert np.linalg.norm(se3.so3_exp(back) - se3.so3_exp(phi)) < 1e-12
        assert abs(np.linalg.norm(back) - (np.pi - eps)) < 1e-9


def test_small_angle_precision() -> None:
    phi = np.array([3e-9, -1e-9, 2e-9])
    np.testing.assert_allclose(se3.so3_log(se3.so3_exp(phi)), phi, rtol=1e-12)


@pytest.mark.parametrize("scale", [1e-9, 1e-4, 0.02, 0.06, 0.7, 2.5, 3.1])
def test_left_jacobian_matches_finite_differences(scale: float) -> None:
    rng = np.random.default_rng(7)
    xi = rng.normal(size=6)
    xi[3:] *= scale / np.linalg.norm(xi[3:])
    T0_inv = se3.inverse(se3.se3_exp(xi))
    h = 1e-6
    numeric = np.zeros((6, 6))
    for i in range(6):
        d = np.zeros(6)
        d[i] = h
        numeric[:, i] = (se3.se3_log(se3.se3_exp(xi + d) @ T0_inv)
                         - se3.se3_log(se3.se3_exp(xi - d) @ T0_inv)) / (2 * h)
    J = se3.se3_left_jacobian(xi)
    np.testing.assert_allclose(J, numeric, atol=1e-8)
    np.testing.assert_allclose(se3.se3_left_jacobian_inv(xi) @ J, np.eye(6), atol=1e-12)
    phi = xi[3:]
    np.testing.assert_allclose(se3.so3_left_jacobian_inv(phi) @ se3.so3_left_jacobian(phi),
                               np.eye(3), atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(transforms(), st.tuples(*[st.floats(-1, 1)] * 6).map(np.array))
def test_adjoint(T: np.ndarray, d: np.ndarray) -> None:
    lhs = T @ se3.se3_exp(d) @ se3.inverse(T)
    np.testing.assert_allclose(lhs, se3.se3_exp(se3.adjoint(T) @ d), atol=1e-9)


def test_conversions_round_trip() -> None:
    rng = np.random.default_rng(1)
    for _ in range(50):
        T = se3.make_transform(Rotation.random(random_state=rng.integers(1 << 30)).as_matrix(),
                               rng.normal(size=3))
        np.testing.assert_allclose(se3.transform_from_xyz_rpy(se3.xyz_rpy_from_transform(T)), T,
                                   atol=1e-12)
        q = se3.quat_xyzw_from_matrix(T[:3, :3])
        assert q[3] >= 0
        np.testing.assert_allclose(se3.matrix_from_quat_xyzw(q), T[:3, :3], atol=1e-12)
        np.testing.assert_allclose(se3.matrix_from_quat_wxyz(se3.quat_wxyz_from_matrix(T[:3, :3])),
                                   T[:3, :3], atol=1e-12)
        np.testing.assert_allclose(se3.matrix_from_rotvec(se3.rotvec_from_matrix(T[:3, :3])),
                                   T[:3, :3], atol=1e-12)


def test_xyz_rpy_convention_is_extrinsic_xyz() -> None:
    roll, pitch, yaw = 0.1, -0.2, 0.3

    def rx(a: float) -> np.ndarray:
        c, s = np.cos(a), np.sin(a)
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])

    def ry(a: float) -> np.ndarray:
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])

    def rz(a: float) -> np.ndarray:
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])

    T = se3.transform_from_xyz_rpy([1, 2, 3, roll, pitch, yaw])
    np.testing.assert_allclose(T[:3, :3], rz(yaw) @ ry(pitch) @ rx(roll), atol=1e-15)
    np.testing.assert_allclose(T[:3, 3], [1, 2, 3])


def test_ssc_operators() -> None:
    a = np.array([1.0, -2.0, 0.5, 0.1, -0.3, 1.2])
    b = np.array([0.3, 0.2, -0.1, -0.05, 0.2, -0.4])
    ab = se3.ssc_oplus(a, b)
    np.testing.assert_allclose(
        se3.transform_from_xyz_rpy(ab),
        se3.transform_from_xyz_rpy(a) @ se3.transform_from_xyz_rpy(b), atol=1e-12)
    np.testing.assert_allclose(se3.ssc_oplus(a, se3.ssc_inverse(a)), np.zeros(6), atol=1e-12)
    np.testing.assert_allclose(se3.ssc_ominus(a, a), np.zeros(6), atol=1e-12)
    np.testing.assert_allclose(se3.ssc_oplus(b, se3.ssc_ominus(a, b)), a, atol=1e-12)


def test_covariance_propagation_monte_carlo() -> None:
    rng = np.random.default_rng(3)
    T_ab = se3.transform_from_xyz_rpy([0.5, -0.2, 1.0, 0.3, -0.1, 0.7])
    T_bc = se3.transform_from_xyz_rpy([-0.1, 0.4, 0.2, -0.2, 0.5, 0.1])
    L1 = np.diag([0.01, 0.02, 0.015, 0.002, 0.003, 0.001])
    L2 = np.diag([0.02, 0.01, 0.01, 0.004, 0.001, 0.002])
    cov_ab, cov_bc = L1 @ L1, L2 @ L2
    n = 20000
    d1 = rng.normal(size=(n, 6)) @ L1
    d2 = rng.normal(size=(n, 6)) @ L2
    T_ac = T_ab @ T_bc
    samples = np.array([se3.se3_log(se3.se3_exp(x) @ T_ab @ se3.se3_exp(y) @ T_bc
                                    @ se3.inverse(T_ac)) for x, y in zip(d1, d2, strict=False)])
    predicted = se3.compose_covariance(T_ab, cov_ab, cov_bc)
    empirical = np.cov(samples.T)
    assert np.max(np.abs(empirical - predicted)) < 0.05 * np.max(np.abs(predicted))
    inv_samples = np.array([se3.se3_log(se3.inverse(se3.se3_exp(x) @ T_ab) @ T_ab) for x in d1])
    predicted_inv = se3.inverse_covariance(T_ab, cov_ab)
    assert np.max(np.abs(np.cov(inv_samples.T) - predicted_inv)) < 0.05 * np.max(predicted_inv)


def test_transform_points_matches_matrix_product() -> None:
    rng = np.random.default_rng(0)
    T = se3.se3_exp(rng.normal(size=6))
    P = rng.normal(size=(100, 3))
    np.testing.assert_allclose(se3.transform_points(T, P), P @ T[:3, :3].T + T[:3, 3], atol=1e-14)


@pytest.mark.parametrize(
    "bad, words",
    [
        (np.eye(3), "shape"),
        (np.full((4, 4), np.nan), "NaN"),
        (np.diag([1.0, 1.0, -1.0, 1.0]), "orthonormal"),
        (np.diag([2.0, 1.0, 1.0, 1.0]), "orthonormal"),
        (np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [1, 0, 0, 1]]), "last row"),
    ],
)
def test_validate_transform_rejects(bad: np.ndarray, words: str) -> None:
    with pytest.raises(InputFormatError, match=words):
        se3.validate_transform(bad, "T_cam0_lidar")
