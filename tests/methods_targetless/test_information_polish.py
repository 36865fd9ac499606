"""The final search along the Fisher information's principal axes (option
``information_polish`` of mi/chi2/nid): a narrow diagonal ridge that axis steps stop on."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import pytest

from camlidar.costs.scan_image_cost import HistogramCost, prepare_pairs
from camlidar.data.scan_image import ScanImageObservations
from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.methods.registry import get_method, resolve_config
from camlidar.methods.targetless import make_cost, reflectivity_contrast_observations
from camlidar.optim.compass_search import compass_search, information_directions
from camlidar.optim.pose_search import PoseChart
from camlidar.sim.spinning_lidar import draw_spinning_lidar, spinning_lidar_scene

# A ridge along s0 = s3 (translation x against rotation x in scaled units), 400 times
# steeper across than along and its weakest direction (the other axes' curvature is 2),
# with its top at s0 = s3 = 0.8.
_H = np.zeros((6, 6))
_H[np.ix_([0, 3], [0, 3])] = [[200.5, -199.5], [-199.5, 200.5]]
_H += np.diag([0, 2, 2, 0, 2, 2])
_TOP = np.r_[0.8, 0, 0, 0.8, 0, 0]


def _ridge(chart: PoseChart) -> Callable[[np.ndarray], np.ndarray]:
    """The ridge as an objective of (M, 4, 4) poses in ``chart``."""

    def f(T: np.ndarray) -> np.ndarray:
        d = np.array([chart.coords(t) for t in T]) - _TOP
        return -0.5 * np.einsum("mi,ij,mj->m", d, _H, d)
    return f


def _default_cost(obs: ScanImageObservations) -> HistogramCost:
    """`mi`'s default statistic at the finest level on ``obs``, its points taken at the
    nominal (the truth in these tests)."""
    d = get_method("mi").defaults
    cost = make_cost("mi", prepare_pairs(reflectivity_contrast_observations(obs, d),
                                         obs.nominal), d, 0.0)
    assert isinstance(cost, HistogramCost)
    return cost


def _ridge_peak(cost: HistogramCost, T: np.ndarray, half_width: float) -> float:
    """Where ``cost`` peaks along the ridge through ``T``, in ridge units (a unit: 8.6 mm
    down and 0.051 deg of pitch, which keeps points 10 m deep in place): a parabola through
    the 9 best-centred of the points 0.05 units apart over ``±half_width``."""
    unit = np.r_[0, 0.0086, 0, np.radians(0.051), 0, 0]
    steps = np.linspace(-half_width, half_width, round(40 * half_width) + 1)
    v = cost(np.stack([se3.se3_exp(s * unit) @ T for s in steps]))
    j = int(np.argmax(v))
    a, b, _ = np.polyfit(steps[max(j - 4, 0):j + 5], v[max(j - 4, 0):j + 5], 2)
    return float(-b / (2 * a))


def test_axis_steps_stop_on_a_diagonal_ridge_and_its_principal_axes_do_not() -> None:
    chart = PoseChart(np.eye(4))
    f = _ridge(chart)
    axes = compass_search(f, chart, start_step=0.5, min_step=0.02)
    # every axis step is downhill long before the top: it stops near where it started
    assert np.linalg.norm(axes.s - _TOP) > 0.5, axes.s
    # the information in unscaled coordinates whose scaled version is the ridge's Hessian
    D_inv = np.diag(1.0 / chart.scale)
    dirs = information_directions(D_inv @ _H @ D_inv, chart)
    np.testing.assert_allclose(dirs.T @ dirs, np.eye(6), atol=1e-12)
    # weakest first: along the ridge (s0 = s3)
    assert abs(abs(dirs[0, 0]) - np.sqrt(0.5)) < 1e-9 and abs(dirs[0, 0] - dirs[3, 0]) < 1e-9
    along = compass_search(f, chart, start_step=0.5, min_step=0.02, directions=dirs)
    assert np.linalg.norm(along.s - _TOP) < 0.02, along.s
    # the six axes as directions: the axis search itself, step for step
    same = compass_search(f, chart, start_step=0.5, min_step=0.02, directions=np.eye(6))
    np.testing.assert_array_equal(same.s, axes.s)


def test_on_a_street_it_climbs_the_ridge_the_axis_search_stopped_on() -> None:
    # street 10003, draw 1, 10 stops at 414 x 125, the local stage from the truth (measured):
    # the axis search ends 0.40 units short of the statistic's peak along the ridge (a unit:
    # 8.6 mm down and 0.051 deg of pitch, which keeps points 10 m deep in place); the
    # principal-axis rounds end 0.03 units from it. That peak is the statistic's own, 3.1
    # mm / 0.024 deg out along the ridge from the truth (the ridge offset in docs/targetless.md).
    # Measured again on another machine, where the same code and seeds give other bits: 0.35
    # and 0.14, and from starts one unit out either side the rounds end 0.15 units from the
    # peak, on their side; the top is that flat.
    ds = draw_spinning_lidar(spinning_lidar_scene(10003, scene="street", n_scans=10,
                                                  width=414, height=125), 1)
    obs = dataclasses.replace(ds.observations, nominal=ds.truth.primary.T)
    m = get_method("mi")
    assert m.defaults["information_polish"] is True
    local = {"global_search": False, "peak_fit": False}  # the polish's own end
    new = m.calibrate(obs, resolve_config(m, local), None).primary.T
    old = m.calibrate(obs, resolve_config(m, {**local, "information_polish": False}),
                      None).primary.T
    cost = _default_cost(obs)
    assert cost(new[None])[0] > cost(old[None])[0]
    short_new, short_old = abs(_ridge_peak(cost, new, 1.0)), abs(_ridge_peak(cost, old, 1.0))
    assert short_new < 0.2 < 0.3 < short_old and short_new < 0.5 * short_old


def test_ridge_scan_auto_is_the_default_and_off_on_laser_lines() -> None:
    # The default (None) and "auto" (as the command line gives it) are one setting: on a
    # sweep with its rings it leaves the scan off, the same bits as false.
    ds = draw_spinning_lidar(spinning_lidar_scene(1, scene="garage", n_scans=2, width=207,
                                                  height=63), 0)
    m = get_method("mi")
    assert m.defaults["ridge_scan"] is None
    runs = [m.calibrate(ds.observations, resolve_config(m, opts), None)
            for opts in ({}, {"ridge_scan": "auto"}, {"ridge_scan": False})]
    assert all(r.diagnostics["ridge_scan"] is False for r in runs)
    assert all(np.array_equal(r.primary.T, runs[0].primary.T) for r in runs)


@pytest.mark.parametrize("option", ["information_polish", "ridge_scan", "peak_fit"])
def test_the_option_is_a_boolean(option: str) -> None:
    ds = draw_spinning_lidar(spinning_lidar_scene(1, scene="garage", n_scans=2, width=207,
                                                  height=63), 0)
    m = get_method("mi")
    cfg = {**resolve_config(m, {}), option: "yes"}
    with pytest.raises(InputFormatError, match=f"option {option}: expected true"):
        m.calibrate(ds.observations, cfg, None)


def test_the_ridge_scan_reaches_the_peak_the_climbs_stop_short_of() -> None:
    # street 10006, draw 2, 10 stops at 414 x 125, the local stage from the truth (measured):
    # along the ridge the statistic climbs 4.5e-4 over 1 unit in small steps with bumps
    # between them, and the compass steps (axes and information's axes) stop on the first,
    # 0.99 units short of the peak; the ridge scan ends 0.02 units from it, +5.5e-4 higher.
    # That peak is the statistic's own, 10 mm out in rho_y: this street's ridge offset.
    ds = draw_spinning_lidar(spinning_lidar_scene(10006, scene="street", n_scans=10,
                                                  width=414, height=125), 2)
    obs = dataclasses.replace(ds.observations, nominal=ds.truth.primary.T)
    m = get_method("mi")
    local = {"global_search": False, "peak_fit": False}  # the searches' own ends
    scanned = m.calibrate(obs, resolve_config(m, {**local, "ridge_scan": True}), None)
    climbed = m.calibrate(obs, resolve_config(m, {**local, "ridge_scan": False}), None)
    cost = _default_cost(obs)
    T_new, T_old = scanned.primary.T, climbed.primary.T
    assert cost(T_new[None])[0] > cost(T_old[None])[0] + 3e-4
    assert scanned.diagnostics["cost"] > climbed.diagnostics["cost"] + 3e-4
    assert abs(_ridge_peak(cost, T_new, 1.5)) < 0.1 < 0.6 < _ridge_peak(cost, T_old, 1.5)


def _smooth_ridge_top(cost: HistogramCost, T: np.ndarray) -> float:
    """Where a parabola fitted by least squares to ``cost`` along the ridge through ``T``
    (81 points over ±2 ridge units, the bumps and all) has its top, in ridge units."""
    unit = np.r_[0, 0.0086, 0, np.radians(0.051), 0, 0]
    steps = np.linspace(-2.0, 2.0, 81)
    a, b, _ = np.polyfit(steps, cost(np.stack([se3.se3_exp(s * unit) @ T for s in steps])), 2)
    return float(-b / (2 * a))


def test_the_peak_fit_ends_on_the_top_of_the_ridge_not_on_a_bump() -> None:
    # street 10002, 10 stops at 414 x 125, the local stage from the truth, two noise draws
    # (measured): the searches end on bumps on the ridge's far side, rho_y -3.1 and -2.6 mm,
    # 0.36 units short of a parabola's top fitted along the ridge through them; the fitted
    # peak puts both draws at +1.4 and +1.5 mm, 0.11-0.14 units from that top: the top of
    # the smooth peak the bumps sit on (this street's own ridge offset), the same for both.
    scene = spinning_lidar_scene(10002, scene="street", n_scans=10, width=414, height=125)
    m = get_method("mi")
    assert m.defaults["peak_fit"] is None  # auto: on, the lines lie 8 px apart here
    rho_y_fit = []
    for draw in (0, 1):
        ds = draw_spinning_lidar(scene, draw)
        obs = dataclasses.replace(ds.observations, nominal=ds.truth.primary.T)
        fitted = m.calibrate(obs, resolve_config(m, {"global_search": False}), None)
        searched = m.calibrate(obs, resolve_config(m, {"global_search": False,
                                                       "peak_fit": False}), None)
        assert fitted.diagnostics["peak_fit"] is True
        assert searched.diagnostics["peak_fit"] is False
        cost = _default_cost(obs)
        T_fit, T_end = fitted.primary.T, searched.primary.T
        assert abs(_smooth_ridge_top(cost, T_fit)) < 0.2 < 0.3 < _smooth_ridge_top(cost, T_end)
        e_fit = se3.se3_log(T_fit @ se3.inverse(ds.truth.primary.T))
        e_end = se3.se3_log(T_end @ se3.inverse(ds.truth.primary.T))
        assert e_end[1] < -2e-3 and 0.9e-3 < e_fit[1] < 2e-3, (e_end[:3], e_fit[:3])
        rho_y_fit.append(e_fit[1])
        # A box half as wide along the flat axes (measured: rho_y -1.24 and -0.46 mm, phi_x
        # -0.001 and +0.001 deg, against +1.39 / +1.46 mm and +0.014 / +0.012 deg): nearer
        # the truth along the ridge, resolved without the default box's fallback.
        narrow = m.calibrate(obs, resolve_config(m, {"global_search": False,
                                                     "peak_fit_half_width": 1.25}), None)
        assert narrow.diagnostics["peak_fit_fallbacks"] == 0
        assert fitted.diagnostics["peak_fit_fallbacks"] == 0
        e_narrow = se3.se3_log(narrow.primary.T @ se3.inverse(ds.truth.primary.T))
        assert abs(e_narrow[1]) < 1.5e-3 and e_narrow[1] < e_fit[1] - 1e-3, e_narrow[:3]
        assert abs(np.degrees(e_narrow[3])) < 0.005 < np.degrees(e_fit[3]), e_narrow[3:]
        if draw == 0:
            # Compared with the default box's top (option peak_fit_agree_units): about 0.3
            # units apart here, so within 0.1 the default's estimate stands, bit for bit,
            # and within 1 the narrower box's.
            for agree, expected, fallbacks in ((0.1, fitted, 1), (1.0, narrow, 0)):
                r = m.calibrate(obs, resolve_config(m, {
                    "global_search": False, "peak_fit_half_width": 1.25,
                    "peak_fit_agree_units": agree}), None)
                np.testing.assert_array_equal(r.primary.T, expected.primary.T)
                assert r.diagnostics["peak_fit_fallbacks"] == fallbacks
    assert abs(rho_y_fit[0] - rho_y_fit[1]) < 0.3e-3
