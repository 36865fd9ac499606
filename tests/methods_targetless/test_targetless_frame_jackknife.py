"""Option frame_jackknife of mi/chi2/nid/edge: leave-one-frame-out spread, on the simulator."""

from __future__ import annotations

import numpy as np
import pytest

from camlidar.costs.scan_image_cost import PrepCache
from camlidar.errors import InputFormatError, InsufficientDataError
from camlidar.geometry import se3
from camlidar.methods.registry import get_method, resolve_config
from camlidar.methods.targetless import calibrate_scan_image
from camlidar.sim.spinning_lidar import simulate_spinning_lidar


@pytest.fixture(scope="module")
def garage6():  # type: ignore[no-untyped-def]
    return simulate_spinning_lidar(1, scene="garage", n_scans=6, width=414, height=125)


@pytest.fixture(scope="module")
def runs(garage6):  # type: ignore[no-untyped-def]
    m = get_method("mi")
    plain = m.calibrate(garage6.observations, resolve_config(m, {}), None)
    jack = m.calibrate(garage6.observations, resolve_config(m, {"frame_jackknife": True}), None)
    return plain, jack


def test_default_is_off_and_the_estimate_does_not_change(runs) -> None:  # type: ignore[no-untyped-def]
    plain, jack = runs
    assert get_method("mi").defaults["frame_jackknife"] is False
    assert "frame_jackknife" not in plain.diagnostics
    assert np.array_equal(plain.primary.T, jack.primary.T)
    assert plain.diagnostics["crlb_sigma_mm"] == jack.diagnostics["crlb_sigma_mm"]


def test_jackknife_covariance_from_the_leave_one_out_runs(garage6, runs) -> None:  # type: ignore[no-untyped-def]
    plain, jack = runs
    jk = jack.diagnostics["frame_jackknife"]
    assert jk["frames"] == 6 and len(jk["offsets_mm_deg"]) == 6
    # Leave frame 1 out by hand: the same whole-method run the option makes.
    obs = garage6.observations
    m = get_method("mi")
    cfg = resolve_config(m, {"covariance": False})
    sub = calibrate_scan_image(obs.subset(frames=[0, 2, 3, 4, 5]), "mi", cfg, None, "mi")
    x = se3.se3_log(sub.primary.T @ se3.inverse(jack.primary.T))
    np.testing.assert_allclose(jk["offsets_mm_deg"][1][:3], x[:3] * 1000, atol=1e-3)
    np.testing.assert_allclose(jk["offsets_mm_deg"][1][3:], np.degrees(x[3:]), atol=1e-4)
    # (n-1)/n sum of outer products of the centred offsets, added to the model covariance.
    X = np.array(jk["offsets_mm_deg"], dtype=float)
    X = np.c_[X[:, :3] / 1000, np.radians(X[:, 3:])]
    d = X - X.mean(0)
    cov_jk = 5 / 6 * d.T @ d
    added = jack.primary.covariance - plain.primary.covariance
    np.testing.assert_allclose(added, cov_jk, atol=1e-8, rtol=1e-3)
    assert np.linalg.eigvalsh(added).min() > -1e-12  # never smaller than the model's
    np.testing.assert_allclose(
        jk["sigma_deg"], np.degrees(np.sqrt(np.diag(cov_jk)[3:])), atol=2e-4
    )
    assert "frame jackknife" in jack.diagnostics["covariance"]


def test_a_trustworthy_simulated_garage_has_a_small_jackknife(garage6, runs) -> None:  # type: ignore[no-untyped-def]
    plain, jack = runs
    jk = jack.diagnostics["frame_jackknife"]
    # Measured 0.041 deg / 3.5 mm, 0.96 model sigmas: in simulation the frames agree as the
    # CRLB says. On KITTI with 2-3 frames the same figures are 1.4-6.3 deg / 7-40 cm and
    # 94-314 sigmas; with 10 frames of drive 0005 0.17-0.23 deg / 2.9-6.5 cm, 14-26 sigmas.
    assert jk["rotation_deg"] < 0.08 and jk["translation_mm"] < 7.0, jk
    assert 0.3 < jk["sigmas_of_model_covariance"] < 2.0, jk
    sig_plain, sig = plain.primary.sigma(), jack.primary.sigma()
    assert sig_plain is not None and sig is not None and np.all(sig >= sig_plain)
    T_true = garage6.truth.primary.T
    e = se3.se3_log(jack.primary.T @ se3.inverse(T_true))
    assert float(e @ np.linalg.solve(jack.primary.covariance, e)) < 12.59  # chi2(6) 95 %


def test_jackknife_needs_two_frames_and_a_bool(garage6) -> None:  # type: ignore[no-untyped-def]
    obs = garage6.observations
    m = get_method("mi")
    cfg = resolve_config(m, {"frame_jackknife": True, "global_search": False,
                             "covariance": False})
    with pytest.raises(InsufficientDataError, match="at least 2 frames"):
        calibrate_scan_image(obs.subset(frames=[0]), "mi", cfg, None, "mi")
    with pytest.raises(InputFormatError, match="frame_jackknife"):
        calibrate_scan_image(obs, "mi", {**cfg, "frame_jackknife": "yes"}, None, "mi")


@pytest.mark.parametrize("statistic", ["mi", "edge"])
def test_subsets_reuse_the_frames_preparation_bit_for_bit(garage6, statistic) -> None:  # type: ignore[no-untyped-def]
    # The jackknife prepares each frame once (PrepCache): a subset run through a cache that
    # the full run filled gives the same bits as one that prepares everything afresh.
    obs = garage6.observations
    m = get_method(statistic)
    cfg = resolve_config(m, {"covariance": False})
    cache = PrepCache()
    calibrate_scan_image(obs, statistic, cfg, None, statistic, prep_cache=cache)
    filled = len(cache)
    keep = [0, 2, 3, 5]
    warm = calibrate_scan_image(obs.subset(frames=keep), statistic, cfg, None, statistic,
                                prep_cache=cache)
    cold = calibrate_scan_image(obs.subset(frames=keep), statistic, cfg, None, statistic)
    assert len(cache) == filled  # every frame and image came from the cache
    assert np.array_equal(warm.primary.T, cold.primary.T)
    strip = ("seconds",)
    assert ({k: v for k, v in warm.diagnostics.items() if k not in strip}
            == {k: v for k, v in cold.diagnostics.items() if k not in strip})
