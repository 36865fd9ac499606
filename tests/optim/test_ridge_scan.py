"""Ridge scans (``optim.ridge_scan``): a quadratic fitted around a pose sees through bumps
that stop every local step, and a scan along its flattest axes finds the higher ridge; the
fit's own top along them (``quadratic_peak``) does not follow the bumps at all."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from camlidar.optim.compass_search import compass_search, information_directions
from camlidar.optim.pose_search import PoseChart
from camlidar.optim.ridge_scan import quadratic_fit, quadratic_peak, ridge_scan

# A ridge along u = (e0 + e3) / sqrt(2) (scaled units), 250 times steeper across than along,
# with its top 1.6 units out along it, and ripples along it (wavelength 0.8 units, amplitude
# 0.02) that put a local maximum at the origin: the statistic's bumps on a flat ridge.
_U = np.r_[1.0, 0, 0, 1.0, 0, 0] / np.sqrt(2.0)
_ACROSS = np.eye(6) - np.outer(_U, _U)
_TOP = 1.6


def _value(s: np.ndarray) -> np.ndarray:
    t = s @ _U
    across = s @ _ACROSS
    return (-0.02 * (t - _TOP) ** 2 - 5.0 * np.sum(across**2, axis=-1)
            + 0.02 * np.cos(2 * np.pi * t / 0.8))


def _bumpy_ridge(chart: PoseChart) -> Callable[[np.ndarray], np.ndarray]:
    def f(T: np.ndarray) -> np.ndarray:
        return _value(np.array([chart.coords(t) for t in T]))
    return f


def test_the_quadratic_fit_is_exact_on_a_quadratic() -> None:
    rng = np.random.default_rng(3)
    A = rng.normal(size=(6, 6))
    H = -(A @ A.T) - np.eye(6)
    g = rng.normal(size=6)
    S = rng.uniform(-1.5, 1.5, (60, 6))
    v = 0.7 + S @ g + 0.5 * np.einsum("mi,ij,mj->m", S, H, S)
    v[::7] = -np.inf  # left out: outside the bounds
    g_fit, H_fit = quadratic_fit(S, v)
    np.testing.assert_allclose(g_fit, g, atol=1e-9)
    np.testing.assert_allclose(H_fit, H, atol=1e-9)


def test_the_scan_leaves_the_bump_every_local_step_stops_on() -> None:
    chart = PoseChart(np.eye(4))
    f = _bumpy_ridge(chart)
    # the compass steps along the axes and along the ridge's own principal axes both stop
    # on the ripple at the origin, 1.6 units short of the top
    axes = compass_search(f, chart, start_step=0.5, min_step=0.02)
    H = -np.diag(np.full(6, 10.0)) + (10.0 - 0.04) * np.outer(_U, _U)
    D_inv = np.diag(1.0 / chart.scale)
    along = compass_search(f, chart, start_step=0.5, min_step=0.02,
                           directions=information_directions(-(D_inv @ H @ D_inv), chart))
    for r in (axes, along):
        assert abs(r.s @ _U) < 0.2, r.s
    r = ridge_scan(f, chart, np.random.default_rng(0))
    assert r.value > float(_value(along.s)) + 0.04
    assert abs(r.s @ _U - _TOP) < 0.05, r.s
    assert np.linalg.norm(r.s @ _ACROSS) < 0.05
    assert r.evaluations == 1 + 120 + 120 + 2 * 50  # the origin, two fits, two lines
    assert abs(r.value - float(_value(r.s))) < 1e-12


def test_at_the_top_of_a_smooth_peak_it_stays() -> None:
    chart = PoseChart(np.eye(4))

    def f(T: np.ndarray) -> np.ndarray:
        s = np.array([chart.coords(t) for t in T])
        return -np.sum(s**2, axis=1)

    r = ridge_scan(f, chart, np.random.default_rng(0))
    np.testing.assert_array_equal(r.s, np.zeros(6))
    assert r.value == 0.0


def test_too_few_finite_samples_leave_the_origin() -> None:
    chart = PoseChart(np.eye(4))

    def f(T: np.ndarray) -> np.ndarray:
        # finite only within 0.3 units: a handful of the box's samples
        s = np.array([chart.coords(t) for t in T])
        return np.where(np.max(np.abs(s), axis=1) < 0.3, -np.sum(s**2, axis=1), -np.inf)

    r = ridge_scan(f, chart, np.random.default_rng(0))
    np.testing.assert_array_equal(r.s, np.zeros(6))
    assert r.evaluations == 121


def test_the_same_rng_seed_gives_the_same_bits() -> None:
    chart = PoseChart(np.eye(4))
    f = _bumpy_ridge(chart)
    a = ridge_scan(f, chart, np.random.default_rng(5))
    b = ridge_scan(f, chart, np.random.default_rng(5))
    np.testing.assert_array_equal(a.s, b.s)
    assert a.value == b.value


def test_the_second_fit_follows_the_ridge_of_a_peak_that_is_not_quadratic() -> None:
    # A peak that flattens away from its top (each steep direction saturates, as a
    # statistic does far from the pose) and a ridge along u (rho_y against phi_x, as on a
    # street) with its top 2 units out. The box's one fit is tilted by the saturation and
    # its line passes 0.17-0.26 units beside the ridge's top; the second fit, over
    # half-widths that follow the first one's curvatures, finds the ridge.
    u = np.r_[0, 0.86, 0, 0.51, 0, 0]
    u /= np.linalg.norm(u)
    B = np.linalg.qr(np.c_[u, np.random.default_rng(1).normal(size=(6, 5))])[0]
    B[:, 0] *= np.sign(B[:, 0] @ u)  # the first column is u
    curvature = np.r_[0.002, 0.006, 0.02, 0.04, 0.045]

    def value(s: np.ndarray) -> np.ndarray:
        c = s @ B
        return (-np.sum(0.3 * (1 - np.exp(-c[:, 1:] ** 2 * curvature / 0.3)), axis=1)
                - 3e-4 * (c[:, 0] - 2) ** 2)

    chart = PoseChart(np.eye(4))

    def f(T: np.ndarray) -> np.ndarray:
        return value(np.array([chart.coords(t) for t in T]))

    for seed in range(3):
        once = ridge_scan(f, chart, np.random.default_rng(seed), refine=False)
        twice = ridge_scan(f, chart, np.random.default_rng(seed), refine=True)
        assert np.linalg.norm(once.s - (once.s @ u) * u) > 0.15
        assert abs(twice.s @ u - 2.0) < 0.05
        assert np.linalg.norm(twice.s - (twice.s @ u) * u) < 0.01
        assert twice.value > once.value + 5e-5


def _quadratic(chart: PoseChart, A: np.ndarray, top: np.ndarray,
               ) -> Callable[[np.ndarray], np.ndarray]:
    def f(T: np.ndarray) -> np.ndarray:
        d = np.array([chart.coords(t) for t in T]) - top
        return 0.3 - 0.5 * np.einsum("mi,ij,mj->m", d, A, d)
    return f


def _basis(seed: int) -> np.ndarray:
    return np.linalg.qr(np.random.default_rng(seed).normal(size=(6, 6)))[0]


def test_the_peak_fit_finds_a_quadratic_top_along_the_flat_axes_exactly() -> None:
    # Four steep directions and two flat ones (a ridge); the top lies 1.2 and -0.8 units
    # out along the flat ones and 0.1 along a steep one, which the fit leaves to the search.
    V = _basis(2)
    A = V @ np.diag([10.0, 8.0, 6.0, 4.0, 0.05, 0.02]) @ V.T
    flat = 1.2 * V[:, 4] - 0.8 * V[:, 5]
    chart = PoseChart(np.eye(4))
    r = quadratic_peak(_quadratic(chart, A, flat + 0.1 * V[:, 0]), chart,
                       np.random.default_rng(0))
    np.testing.assert_allclose(r.s, flat, atol=1e-8)
    assert r.evaluations == 1 + 120 + 120 + 1  # the origin, two fits, the top
    assert r.resolved == 2
    r0 = quadratic_peak(_quadratic(chart, A, flat), chart, np.random.default_rng(0))
    np.testing.assert_allclose(r0.s, flat, atol=1e-8)
    assert abs(r0.value - 0.3) < 1e-12


def test_the_peak_fit_does_not_follow_the_bumps_that_the_scan_takes() -> None:
    # The ridge of the module's test with its top at the origin and its ripples shifted by
    # eight phases: the scan's best point jumps between the ripples' crests, the fit's top
    # stays within 0.1 units of the ridge's.
    chart = PoseChart(np.eye(4))
    scan_t, peak_t = [], []
    for phase in np.linspace(0.0, 2 * np.pi, 8, endpoint=False):
        def f(T: np.ndarray, phase: float = phase) -> np.ndarray:
            s = np.array([chart.coords(t) for t in T])
            t = s @ _U
            return (-0.02 * t**2 - 5.0 * np.sum((s @ _ACROSS) ** 2, axis=-1)
                    + 0.02 * np.cos(2 * np.pi * t / 0.8 + phase))
        scan_t.append(ridge_scan(f, chart, np.random.default_rng(0)).s @ _U)
        r = quadratic_peak(f, chart, np.random.default_rng(0), samples=240)
        peak_t.append(r.s @ _U)
        assert np.linalg.norm(r.s @ _ACROSS) < 0.01
    assert np.std(scan_t) > 0.2, scan_t
    assert np.max(np.abs(peak_t)) < 0.1, peak_t


def test_the_peak_fit_leaves_a_direction_without_a_top_and_a_top_out_of_bounds() -> None:
    V = _basis(4)
    chart = PoseChart(np.eye(4))
    # the flattest direction curves up (a saddle): only the other flat one moves
    A = V @ np.diag([10.0, 8.0, 6.0, 4.0, 0.05, -0.02]) @ V.T
    top = 1.2 * V[:, 4] - 0.8 * V[:, 5]
    r = quadratic_peak(_quadratic(chart, A, top), chart, np.random.default_rng(0))
    np.testing.assert_allclose(r.s, 1.2 * V[:, 4], atol=1e-8)
    assert r.resolved == 1
    # the top scores -inf (outside the search's bounds): the origin stays
    f = _quadratic(chart, A, top)

    def bounded(T: np.ndarray) -> np.ndarray:
        v = f(T)
        s = np.array([chart.coords(t) for t in T])
        return np.where(np.abs(s @ V[:, 4]) > 1.0, -np.inf, v)

    r = quadratic_peak(bounded, chart, np.random.default_rng(0))
    np.testing.assert_array_equal(r.s, np.zeros(6))
    assert r.resolved == 0  # not taken
    # a top 2 units out along the flattest direction lies outside a box of half-width 1
    # (not resolved there) and inside the default 2.5
    A = V @ np.diag([10.0, 8.0, 6.0, 4.0, 0.05, 0.02]) @ V.T
    far = 2.0 * V[:, 5]
    narrow = quadratic_peak(_quadratic(chart, A, far), chart, np.random.default_rng(0),
                            half_width=1.0)
    wide = quadratic_peak(_quadratic(chart, A, far), chart, np.random.default_rng(0))
    assert narrow.resolved == 1 and wide.resolved == 2
    np.testing.assert_allclose(wide.s, far, atol=1e-8)


def test_a_narrower_box_puts_the_top_of_a_skewed_peak_nearer_its_own() -> None:
    # Along the ridge -0.02 t^2 + 0.004 t^3, whose top is at t = 0: a quadratic fitted
    # over a box of half-width h takes the cubic as a slope of about 0.6 h^2 times its
    # coefficient, so its top moves out by about 0.06 h^2 units (0.38 at the default 2.5,
    # 0.09 at 1.25).
    chart = PoseChart(np.eye(4))

    def f(T: np.ndarray) -> np.ndarray:
        s = np.array([chart.coords(t) for t in T])
        t = s @ _U
        return -0.02 * t**2 + 0.004 * t**3 - 5.0 * np.sum((s @ _ACROSS) ** 2, axis=-1)

    tops = {}
    for h in (2.5, 1.25):
        r = quadratic_peak(f, chart, np.random.default_rng(0), samples=240, half_width=h)
        assert r.resolved >= 1
        tops[h] = float(r.s @ _U)
    for h, top in tops.items():
        assert abs(top - 0.06 * h**2) < 0.15 * 0.06 * h**2, tops


def test_the_peak_fit_takes_the_top_of_a_ridge_scans_fit_without_sampling_again() -> None:
    # The ripple ridge with its top at the origin: the scan finds nothing higher there, and
    # the top of its fit is what a peak fit drawing the same samples computes, bit for bit,
    # for the one evaluation of the top instead of the fit's 241.
    chart = PoseChart(np.eye(4))

    def f(T: np.ndarray) -> np.ndarray:
        s = np.array([chart.coords(t) for t in T])
        t = s @ _U
        return -0.02 * t**2 - 5.0 * np.sum((s @ _ACROSS) ** 2, axis=-1) - 0.01 * t**4

    scan = ridge_scan(f, chart, np.random.default_rng(3))
    assert scan.fit is not None and scan.fit.evaluations == 241
    np.testing.assert_array_equal(scan.s, np.zeros(6))
    again = quadratic_peak(f, chart, np.random.default_rng(3))
    reused = quadratic_peak(f, chart, np.random.default_rng(99), fit=scan.fit)
    assert np.any(reused.s)
    np.testing.assert_array_equal(reused.s, again.s)
    assert reused.value == again.value
    assert (reused.evaluations, again.evaluations) == (1, 242)
