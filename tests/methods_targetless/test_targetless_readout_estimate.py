"""A rolling shutter's readout estimated with the pose (method option
``estimate_rolling_shutter``), in simulation where the readout and the clock are known
exactly: every image row is rendered from where the car is when that row is exposed."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from targetless_support import given_readout_from_truth, mi_from_truth, rolling_street

from camlidar.cli.main import main
from camlidar.costs.scan_image_cost import HistogramCost, prepare_pairs
from camlidar.errors import CalibrationError, DegenerateConfigurationError, InputFormatError
from camlidar.geometry import se3
from camlidar.io.calibration_file import load_result, save_result
from camlidar.io.dataset import write_dataset
from camlidar.methods.registry import get_method, resolve_config
from camlidar.methods.targetless import calibrate_scan_image
from camlidar.sim.registry import SimulatedDataset
from camlidar.sim.spinning_lidar import simulate_spinning_lidar

READOUT = 0.03  # a 30 ms readout, top row first


def _street(readout: float = READOUT, image_delay: float = 0.0, noise: bool = True,
            n_scans: int = 10) -> SimulatedDataset:
    return rolling_street(readout, image_delay=image_delay, noise=noise, n_scans=n_scans)


@pytest.fixture(scope="module")
def rolling() -> SimulatedDataset:
    return _street()


def _readout_ms(diag: dict[str, Any]) -> tuple[float, float]:
    assert diag["rolling_shutter_estimated"] is True
    return 1000.0 * diag["rolling_shutter_s"], diag["rolling_shutter_sigma_ms"]


def test_noise_free_the_readout_is_the_true_one() -> None:
    # measured on 6 stops: 29.49 ms (sigma 2.2 ms), the pose 0.06 cm / 0.002 deg off (on 10
    # stops 30.04 ms, and 0.20 cm: the statistic's own noise-free bias at 414 x 125, the
    # same pose as with 30.04 ms given)
    err, diag = mi_from_truth(_street(noise=False, n_scans=6), estimate_rolling_shutter=True)
    readout, _ = _readout_ms(diag)
    assert abs(readout - 30.0) < 1.0
    assert np.all(np.abs(err[:3]) < 0.4) and np.all(np.abs(err[3:]) < 0.02)


def test_a_global_shutter_is_found_at_zero() -> None:
    # 0 is the readout's own bound, not the search's: measured 2.09 +- 1.50 ms on 3 stops
    # (0.64 +- 2.16 ms on 6, before the final search along the information's axes)
    _, diag = mi_from_truth(_street(readout=0.0, n_scans=3), estimate_rolling_shutter=True)
    readout, sigma = _readout_ms(diag)
    assert 0.0 <= readout < 3.0 * sigma and sigma < 3.0


def test_with_the_clock_offset_both_are_found() -> None:
    # The clock offset found at readout 0 takes the rows' mean delay (38 ms here); the
    # readout's profile keeps that mean, along the ridge of best offsets, and the offset is
    # taken again at the readout found. measured on 4 stops: readout 34.1 +- 3.4 ms, offset
    # 18.14 +- 2.14 ms, the pose within 0.87 cm (before the final search along the
    # information's axes: 35.3 +- 3.5 and 17.25 +- 2.22 ms, 0.73 cm; on 6 stops 31.2 +- 4.4
    # and 18.97 +- 2.51 ms, 0.38 cm; on 10 stops 29.5 +- 2.4 and 20.55 +- 1.49 ms; with the
    # ridge's slope from the points' mean row alone 25.3 and 23.08 ms)
    err, diag = mi_from_truth(_street(image_delay=0.02, n_scans=4),
                              estimate_rolling_shutter=True, estimate_clock_offset=True)
    readout, r_sigma = _readout_ms(diag)
    offset, o_sigma = diag["clock_offset_ms"], diag["clock_offset_sigma_ms"]
    assert abs(readout - 30.0) < 3.0 * r_sigma and r_sigma < 6.0
    assert abs(offset - 20.0) < 3.0 * o_sigma and o_sigma < 4.0
    assert np.all(np.abs(err[:3]) < 1.0) and np.all(np.abs(err[3:]) < 0.04)
    assert "clock offset, readout) information" in diag["covariance"]


def test_a_readout_beyond_the_bound_is_refused() -> None:
    with pytest.raises(CalibrationError, match=r"highest at the search bound \(\+12 ms\)"):
        mi_from_truth(_street(n_scans=3), estimate_rolling_shutter=True,
                      rolling_shutter_bound_s=0.012)


def test_the_cost_s_readout_moves_the_same_points_as_the_pairs_(rolling: SimulatedDataset
                                                                ) -> None:
    T = rolling.truth.primary.T
    pairs = prepare_pairs(rolling.observations, T)
    cost = HistogramCost(pairs, "mi", smoothing=False)
    fresh = HistogramCost(pairs.with_rolling_shutter(READOUT, T), "mi", smoothing=False)
    np.testing.assert_array_equal(cost.with_rolling_shutter(READOUT, T).histograms(T[None]),
                                  fresh.histograms(T[None]))
    assert not np.array_equal(cost.histograms(T[None]), fresh.histograms(T[None]))
    with pytest.raises(CalibrationError, match="evaluate the cost once first"):
        HistogramCost(pairs, "mi").with_rolling_shutter(READOUT, T)
    # the points fill the lower part of the images: their mean row is below the middle
    assert 0.5 < pairs.mean_row_fraction(T) < 0.9


def test_the_readout_is_found_with_the_pose_and_the_command_says_so(
    rolling: SimulatedDataset, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The command started at the truth (--init, no global stage). Measured: 30.73 +- 1.36
    # ms, the pose 0.38 cm / 0.010 deg off (as a global shutter 8.9 cm along the optical
    # axis; with the readout given 0.08 cm).
    folder = write_dataset("scan-image", rolling.observations, tmp_path / "ds")
    truth = save_result(rolling.truth, tmp_path / "t.yaml")
    out = tmp_path / "r.yaml"
    assert main(["calibrate", "mi", str(folder), "estimate_rolling_shutter=true",
                 "global_search=false", "--init", str(truth), "-o", str(out)]) == 0
    shown = capsys.readouterr().out
    res = load_result(out)
    estimate = res.rolling_shutter_estimate_ms()
    assert estimate is not None and estimate[1] is not None
    readout, sigma = estimate
    assert f"rolling shutter: {readout:.1f} +- {sigma:.1f} ms readout, estimated" in shown
    assert abs(readout - 30.0) < 3.0 * sigma and 0.3 < sigma < 4.0
    xi = se3.se3_log(res.primary.T @ se3.inverse(rolling.truth.primary.T))
    assert np.all(np.abs(xi[:3]) < 0.006) and np.all(np.degrees(np.abs(xi[3:])) < 0.03)
    # the profile's best readout is the estimate, and it fell off on both sides
    diag = dict(res.diagnostics)
    profile = np.array(diag["rolling_shutter_profile"])
    assert profile[np.argmax(profile[:, 1]), 0] == pytest.approx(readout, abs=1e-3)
    assert profile[0, 1] < profile[:, 1].max() - 5e-3
    assert profile[-1, 0] == pytest.approx(100.0) and profile[-1, 1] < profile[:, 1].max()
    # the pose's covariance holds what not knowing the readout costs: wider than given
    _, given = given_readout_from_truth(READOUT)
    assert diag["sigma_mm"][2] > given["sigma_mm"][2]
    assert "readout) information" in diag["covariance"]
    # the overlay, the report and the export read it as they read a given readout
    assert res.rolling_shutter_s() == pytest.approx(readout / 1000.0)
    assert main(["evaluate", str(out), "--truth", str(truth)]) == 0
    assert (f"rolling shutter: {readout:.2f} ms readout against 30.00 ms readout (error "
            f"{readout - 30.0:+.2f} ms") in capsys.readouterr().out
    assert main(["evaluate", str(out), "--truth", str(truth), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["rolling_shutter_error_ms"] == pytest.approx(readout - 30.0)
    exported = tmp_path / "e.json"
    assert main(["export", str(out), "--format", "json", "-o", str(exported)]) == 0
    doc = json.loads(exported.read_text())
    assert doc["rolling_shutter_s"] == pytest.approx(readout / 1000.0)
    assert doc["rolling_shutter_estimated"] is True
    assert doc["rolling_shutter_sigma_s"] == pytest.approx(sigma / 1000.0)
    # a given readout is not an estimate
    given_result = dataclasses.replace(res, diagnostics={"rolling_shutter_s": READOUT})
    assert given_result.rolling_shutter_estimate_ms() is None


@pytest.mark.parametrize("options, match", [
    ({"estimate_rolling_shutter": "yes"}, "must be bool"),
    ({"estimate_rolling_shutter": True, "rolling_shutter_s": 0.03}, "not both"),
    ({"estimate_rolling_shutter": True, "rolling_shutter_bound_s": 0.5},
     r"rolling_shutter_bound_s' of 'mi': expected a value in \(0, 0.2\], got 0.5"),
    ({"estimate_rolling_shutter": True, "rolling_shutter_bound_s": 0.0},
     r"rolling_shutter_bound_s' of 'mi': expected a value in \(0, 0.2\], got 0.0"),
])
def test_bad_options_are_refused(options: dict[str, Any], match: str) -> None:
    still = simulate_spinning_lidar(0, scene="garage", n_scans=2, width=207, height=63)
    with pytest.raises(InputFormatError, match=match):
        mi_from_truth(still, **options)


def test_the_edge_method_and_still_data_are_refused(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    still = simulate_spinning_lidar(0, scene="garage", n_scans=2, width=207, height=63)
    m = get_method("edge")  # its score has no histogram to take a profile and an information of
    with pytest.raises(InputFormatError, match="no option 'estimate_rolling_shutter'"):
        m.calibrate(still.observations, resolve_config(m, {"estimate_rolling_shutter": True}),
                    None)
    # nor through the pipeline's own entry point
    cfg = {**resolve_config(m, {}), "estimate_rolling_shutter": True}
    with pytest.raises(InputFormatError, match="estimate_rolling_shutter: for mi, chi2 and nid"):
        calibrate_scan_image(still.observations, "edge", cfg, None, "edge")
    with pytest.raises(InputFormatError, match="estimate_rolling_shutter: the data do not "
                                               "carry the lidar's motion"):
        mi_from_truth(still, estimate_rolling_shutter=True)
    folder = write_dataset("scan-image", still.observations, tmp_path / "ds")
    assert main(["calibrate", "mi", str(folder), "estimate_rolling_shutter=true",
                 "-o", str(tmp_path / "r.yaml")]) == 1
    err = capsys.readouterr().err.strip()
    assert "estimate_rolling_shutter" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "r.yaml").exists()


def test_the_frame_jackknife_estimates_each_subset_s_readout() -> None:
    # 3 stops at 207 x 63 (small 16 px blocks, so that the covariance has enough of them):
    # each leave-one-out subset estimates its own readout; the stated sigma is the model's
    # and the subsets' spread together
    ds = simulate_spinning_lidar(0, scene="street", n_scans=3, width=207, height=63,
                                 speed=5.0, speed_spread=3.0, yaw_rate_spread=0.2,
                                 deskewed=True, rolling_shutter=READOUT)
    _, diag = mi_from_truth(ds, estimate_rolling_shutter=True, frame_jackknife=True,
                            covariance_block_px=16.0)
    jk = diag["frame_jackknife"]
    subsets = np.array(jk["rolling_shutter_readouts_ms"])
    assert subsets.shape == (3,) and np.all(np.abs(subsets - 30.0) < 10.0)
    spread = float(np.sqrt(2 / 3 * np.sum((subsets - subsets.mean()) ** 2)))
    assert jk["rolling_shutter_sigma_ms"] == pytest.approx(spread, abs=1e-3) and spread > 0
    # total^2 = (tau * CRLB)^2 + spread^2 with tau >= 1
    total = diag["rolling_shutter_sigma_ms"]
    assert total > spread
    assert np.sqrt(total**2 - spread**2) >= diag["rolling_shutter_crlb_sigma_ms"] - 2e-3


def test_a_lidar_at_rest_is_refused_before_the_search(rolling: SimulatedDataset) -> None:
    # every twist 0: a readout moves no point, whatever it is
    frames = tuple(dataclasses.replace(fr, lidar_twist_at_image=tuple(
        np.zeros(6) for _ in fr.lidar_twist_at_image)) for fr in rolling.observations.frames)
    still = dataclasses.replace(rolling, observations=dataclasses.replace(
        rolling.observations, frames=frames))
    with pytest.raises(DegenerateConfigurationError, match="hardly moves at any image"):
        mi_from_truth(still, estimate_rolling_shutter=True)
