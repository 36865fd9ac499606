"""A camera-lidar clock offset estimated with the pose (option ``estimate_clock_offset``), in
simulation where the truth is exact: the simulated camera clock runs ``image_delay`` behind
the lidar's while the car drives at different speeds, so each image is taken further along
than its stamp says."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from targetless_support import mi_from_truth

from camlidar.cli.main import main
from camlidar.costs.scan_image_cost import HistogramCost, prepare_pairs
from camlidar.errors import (
    CalibrationError,
    DegenerateConfigurationError,
    InputFormatError,
)
from camlidar.geometry import se3
from camlidar.io.calibration_file import load_result, save_result
from camlidar.io.dataset import load_dataset, write_dataset
from camlidar.methods.registry import get_method, resolve_config
from camlidar.methods.targetless import calibrate_scan_image
from camlidar.sim.registry import SimulatedDataset
from camlidar.sim.spinning_lidar import simulate_spinning_lidar


def _street(image_delay: float, speed_spread: float = 3.0, noise: bool = True,
            n_scans: int = 10, width: int = 414, height: int = 125, **kw: Any
            ) -> SimulatedDataset:
    noise_kw = {} if noise else {"reflectivity_noise": 0.0, "image_noise": 0.0}
    return simulate_spinning_lidar(0, scene="street", n_scans=n_scans, width=width,
                                   height=height, speed=5.0, speed_spread=speed_spread,
                                   deskewed=True, image_delay=image_delay, **noise_kw, **kw)


@pytest.fixture(scope="module")
def late_camera() -> SimulatedDataset:
    # 10 stops at 2-8 m/s, the camera clock 30 ms behind: 6-24 cm further along than stamped
    return _street(0.03)


def test_the_offset_is_found_and_the_pose_comes_back(late_camera: SimulatedDataset) -> None:
    speeds = [f.lidar_twist_at_image[0][0] for f in late_camera.observations.frames]
    assert 2.0 <= min(speeds) and max(speeds) <= 8.0 and max(speeds) - min(speeds) > 2.0
    # measured: without the offset the pose slides 14.2 cm along the optical axis (the mean
    # speed times 30 ms); with it the offset is 28.82 +- 2.77 ms (CRLB 1.91 ms) and the pose
    # (0.37, 0.13, -0.41) cm / 0.022 deg off, the optical axis's sigma 13.0 mm instead of
    # 3.5 mm
    plain, _ = mi_from_truth(late_camera)
    assert plain[2] < -10.0
    err, diag = mi_from_truth(late_camera, estimate_clock_offset=True)
    offset, sigma = diag["clock_offset_ms"], diag["clock_offset_sigma_ms"]
    assert abs(offset - 30.0) < max(3.0 * sigma, 1.0) and 0.5 < sigma < 6.0
    assert np.all(np.abs(err[:3]) < 1.0) and np.all(np.abs(err[3:]) < 0.04)
    assert diag["clock_offset_crlb_sigma_ms"] <= sigma
    # the pose's covariance includes the offset's uncertainty: wider along the optical axis
    assert diag["sigma_mm"][2] > 5.0
    assert "clock offset" in diag["covariance"]
    profile = np.array(diag["clock_offset_profile"])
    assert profile[:, 0].min() == -50.0 and profile[:, 0].max() == 50.0
    # the estimate is the best offset tried (scores rounded to 1e-6 in the diagnostics)
    assert profile[profile[:, 0] == offset, 1][0] == profile[:, 1].max()
    # and the pose there is the final search's, which climbed +8.3e-5 above where the
    # profile's own search along the axes stopped (on a statistic of 0.2266), moved to the
    # fitted peak's top, which scores as high as the profile's best (measured 0.2265751
    # against 0.226575): not a bump's height (1e-4) below it
    assert diag["peak_fit"] is True
    assert diag["cost"] > profile[:, 1].max() - 2e-5
    assert diag["motion_spread"]["speed_m_s"] > 2.0


def test_the_command_prints_the_offset_of_a_written_dataset(
    late_camera: SimulatedDataset, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # the twists travel through the dataset folder; the method's defaults from the data's
    # nominal (5 cm / 2 deg off; measured 29.75 +- 2.91 ms, the pose 0.019 deg / 3.1 mm off)
    folder = write_dataset("scan-image", late_camera.observations, tmp_path / "ds")
    out = tmp_path / "r.yaml"
    assert main(["calibrate", "mi", str(folder), "estimate_clock_offset=true",
                 "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    line = next(x for x in printed.splitlines() if "clock offset:" in x)
    value = float(line.split("clock offset:")[1].split("+-")[0])
    assert abs(value - 30.0) < 6.0
    assert "(camera stamp + offset = the lidar clock's time of the image)" in line
    res = load_result(out)
    assert res.diagnostics["clock_offset_ms"] == pytest.approx(value, abs=0.01)
    err = se3.se3_log(res.primary.T @ se3.inverse(late_camera.truth.primary.T))
    assert np.linalg.norm(err[:3]) < 0.015 and np.degrees(np.linalg.norm(err[3:])) < 0.06
    # the simulator's truth holds its camera clock, which `camlidar evaluate` compares
    assert late_camera.truth.diagnostics["clock_offset_ms"] == pytest.approx(30.0)
    truth = save_result(late_camera.truth, tmp_path / "truth.yaml")
    assert main(["evaluate", str(out), "--truth", str(truth)]) == 0
    shown = capsys.readouterr().out
    assert f"clock offset: {value:+.2f} ms against +30.00 ms (error {value - 30.0:+.2f} ms" in shown
    assert main(["evaluate", str(out), "--truth", str(truth), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["clock_offset_error_ms"] == pytest.approx(value - 30.0, abs=0.01)
    # overlays and the report's slices draw the points where the offset puts them
    obs = load_dataset(folder).observations
    views = obs.laser_views(res)
    moved = obs.at_clock_offset(res.diagnostics["clock_offset_ms"] / 1000.0)
    for v, f in zip(views, moved.frames, strict=True):
        np.testing.assert_array_equal(v.P_sensor, f.points_for_camera(0))
    shift = np.linalg.norm(views[0].P_sensor - obs.laser_views()[0].P_sensor, axis=1)
    assert 0.03 < shift.max() < 0.3  # 2-8 m/s times 29 ms, turned with the car
    html = tmp_path / "r.html"
    assert main(["report", str(out), str(folder), "--views", "1", "-o", str(html)]) == 0
    page = html.read_text(encoding="utf-8")
    assert f"at the clock offset {value:+.2f} ms" in page
    assert "<h2>Clock offset</h2>" in page and "aria-label='statistic vs clock offset'" in page


def test_noise_free_offset_is_exact_to_the_statistic_s_own_bias() -> None:
    # measured noise-free: 30.06 ms (sigma 1.17 ms) and the pose within 0.13 cm / 0.010
    # deg, the statistic's own noise-free offset on this street at 414 x 125 (0.39 cm /
    # 0.016 deg before the final search along the information's axes)
    err, diag = mi_from_truth(_street(0.03, noise=False), estimate_clock_offset=True)
    assert abs(diag["clock_offset_ms"] - 30.0) < 1.0
    assert np.all(np.abs(err[:3]) < 0.25) and np.all(np.abs(err[3:]) < 0.015)


def test_the_frame_jackknife_adds_the_frames_spread_of_the_offset() -> None:
    # three stops at 207 x 63 (16 px blocks, so that the covariance has enough of them),
    # from the truth: each leave-one-out run estimates its own offset; their spread joins
    # the model's sigma (as the pose's jackknife covariance joins the CRLB's). Measured:
    # 29.05 ms; the three 24.19-32.32 ms, a jackknife of 5.32 ms; sigma 8.10 ms. Measured again
    # on another machine, where the same code and seeds give other bits: 27.39 ms; 19.68-25.36
    # ms, a jackknife of 3.31 ms; sigma 7.10 ms. A run on two of the three frames has about
    # sqrt(3/2) times the sigma of all three: each is held to twice that.
    _, diag = mi_from_truth(_street(0.03, n_scans=3, width=207, height=63),
                            estimate_clock_offset=True, frame_jackknife=True,
                            covariance_block_px=16.0)
    jk = diag["frame_jackknife"]
    offsets = np.array(jk["clock_offsets_ms"])
    sigma = diag["clock_offset_sigma_ms"]
    assert 2.0 < sigma < 15.0
    assert offsets.shape == (3,) and np.all(np.abs(offsets - 30.0) < 2 * np.sqrt(1.5) * sigma)
    spread = np.sqrt(2 / 3 * np.sum((offsets - offsets.mean()) ** 2))
    assert jk["clock_offset_sigma_ms"] == pytest.approx(spread, abs=2e-3)
    model = diag["clock_offset_crlb_sigma_ms"]
    assert sigma >= max(spread, model)


def test_a_constant_speed_cannot_tell_the_offset_from_the_mount() -> None:
    # every frame at 5 m/s turning alike: the offset is one fixed transform; refused before
    # the search, naming the spreads
    ds = _street(0.03, speed_spread=0.0, n_scans=3, yaw_rate=0.1)
    with pytest.raises(DegenerateConfigurationError, match="moves alike at every image"):
        mi_from_truth(ds, estimate_clock_offset=True)


def test_data_without_the_lidar_s_motion_are_refused() -> None:
    still = simulate_spinning_lidar(0, scene="garage", n_scans=2, width=207, height=63)
    assert still.observations.frames[0].lidar_twist_at_image is None
    with pytest.raises(InputFormatError, match="do not carry the lidar's motion"):
        mi_from_truth(still, estimate_clock_offset=True)
    # nor can a result's offset be drawn into such data (read without the poses)
    with pytest.raises(InputFormatError, match="a clock offset needs the lidar's motion"):
        still.observations.at_clock_offset(0.01)


def test_an_offset_beyond_the_bound_is_reported_not_clipped() -> None:
    with pytest.raises(CalibrationError, match=r"highest at the search bound \(\+20 ms\)"):
        mi_from_truth(_street(0.06, n_scans=6), estimate_clock_offset=True,
                      clock_offset_bound_s=0.02)


@pytest.mark.parametrize("options, match", [
    ({"estimate_clock_offset": "yes"}, "estimate_clock_offset"),
    ({"estimate_clock_offset": True, "clock_offset_bound_s": 0}, "clock_offset_bound_s"),
    ({"estimate_clock_offset": True, "clock_offset_bound_s": 2.0}, "clock_offset_bound_s"),
])
def test_bad_options(options: dict[str, Any], match: str) -> None:
    ds = simulate_spinning_lidar(0, scene="garage", n_scans=2, width=207, height=63,
                                 speed=3.0, speed_spread=1.0, deskewed=True)
    with pytest.raises(InputFormatError, match=match):
        mi_from_truth(ds, **options)


def test_edge_has_no_clock_offset_option() -> None:
    with pytest.raises(InputFormatError, match="estimate_clock_offset"):
        resolve_config(get_method("edge"), {"estimate_clock_offset": True})
    # nor through the pipeline's own entry point
    ds = simulate_spinning_lidar(0, scene="garage", n_scans=2, width=207, height=63,
                                 speed=3.0, speed_spread=1.0, deskewed=True)
    cfg = {**resolve_config(get_method("edge"), {}), "estimate_clock_offset": True}
    with pytest.raises(InputFormatError, match="for mi, chi2 and nid"):
        calibrate_scan_image(ds.observations, "edge", cfg, None, "edge")


def test_the_offset_moves_each_pair_along_its_own_twist() -> None:
    ds = simulate_spinning_lidar(1, scene="garage", n_scans=2, width=207, height=63,
                                 speed=4.0, speed_spread=2.0, yaw_rate=0.2, deskewed=True)
    obs = ds.observations
    T = ds.truth.primary.T
    pairs = prepare_pairs(obs, T)
    assert pairs.twist is not None and pairs.twist.shape == (2, 6)
    for k, fr in enumerate(obs.frames):
        np.testing.assert_array_equal(pairs.twist[k], fr.lidar_twist_at_image[0])
    moved = pairs.with_clock_offset(0.04)
    got = moved.pair_transforms(T[None])[0]
    for k in range(2):
        want = T @ se3.se3_exp(-0.04 * pairs.twist[k])
        np.testing.assert_allclose(got[k], want[:3], rtol=0, atol=1e-6)  # float32
    np.testing.assert_array_equal(pairs.with_clock_offset(0.0).pair_transforms(T[None]),
                                  pairs.pair_transforms(T[None]))
    cost = HistogramCost(pairs, "mi")
    with pytest.raises(CalibrationError, match="evaluate the cost once first"):
        cost.with_clock_offset(0.01)
    base = float(cost(T[None])[0])
    assert float(cost.with_clock_offset(0.0)(T[None])[0]) == base
    assert float(cost.with_clock_offset(0.04)(T[None])[0]) != base
