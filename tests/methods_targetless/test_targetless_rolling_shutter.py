"""Rolling-shutter cameras on a moving car (method option ``rolling_shutter_s``), in simulation
where the truth is exact: every image row is rendered from where the car is when that row is
exposed, ``v * readout / H`` after the image's time."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from targetless_support import given_readout_from_truth, mi_from_truth, rolling_street

from camlidar.cli.main import main
from camlidar.costs.scan_image_cost import prepare_pairs
from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.geometry.camera import PinholeCamera
from camlidar.io.calibration_file import load_result, save_result
from camlidar.io.dataset import load_dataset, write_dataset
from camlidar.methods.registry import get_method, resolve_config
from camlidar.sim.camera_sim import render
from camlidar.sim.registry import SimulatedDataset
from camlidar.sim.scene import street_scene
from camlidar.sim.spinning_lidar import simulate_spinning_lidar

READOUT = 0.03  # a 30 ms readout, top row first


def _street(noise: bool = True, image_delay: float = 0.0, n_scans: int = 10
            ) -> SimulatedDataset:
    # stops at 2-8 m/s turning at up to 0.2 rad/s: the last row is seen 6-24 cm further on
    return rolling_street(READOUT, image_delay=image_delay, noise=noise, n_scans=n_scans)


@pytest.fixture(scope="module")
def rolling() -> SimulatedDataset:
    return _street()


def test_the_readout_brings_the_pose_back(rolling: SimulatedDataset) -> None:
    # measured: as a global shutter the pose slides 8.9 cm along the optical axis (the rows'
    # mean delay, 15 ms, times 2-8 m/s); with the readout 0.07 cm / 0.008 deg off
    plain, _ = mi_from_truth(rolling)
    assert plain[2] < -5.0
    err, diag = given_readout_from_truth(READOUT)
    assert np.all(np.abs(err[:3]) < 0.5) and np.all(np.abs(err[3:]) < 0.03)
    assert diag["rolling_shutter_s"] == READOUT


def test_without_an_optimizer_the_readout_moves_no_pose(rolling: SimulatedDataset) -> None:
    # optimizer none keeps the start, a readout given or not: the final search that follows
    # the rows taken again polishes nothing either
    start = rolling.truth.primary.T @ se3.se3_exp(np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.002]))
    obs = dataclasses.replace(rolling.observations, nominal=start)
    m = get_method("mi")
    for readout in (0.0, READOUT):
        cfg = resolve_config(m, {"global_search": False, "optimizer": "none",
                                 "covariance": False, "rolling_shutter_s": readout})
        res = m.calibrate(obs, cfg, None)
        np.testing.assert_allclose(res.primary.T, start, rtol=0, atol=1e-12)
        assert res.rolling_shutter_s() == readout


def test_a_stereo_rig_takes_each_camera_s_rows() -> None:
    # both cameras read out alike, each pair's points at its own camera's rows; measured:
    # 10.7 cm along the optical axis as global shutters, 0.06 cm / 0.002 deg with the readout
    rig = simulate_spinning_lidar(0, scene="street", n_scans=6, cameras=2, width=414,
                                  height=125, speed=5.0, speed_spread=3.0,
                                  yaw_rate_spread=0.2, deskewed=True, rolling_shutter=READOUT)
    plain, _ = mi_from_truth(rig)
    assert plain[2] < -5.0
    err, _ = mi_from_truth(rig, rolling_shutter_s=READOUT)
    assert np.all(np.abs(err[:3]) < 0.5) and np.all(np.abs(err[3:]) < 0.03)


def test_noise_free_the_readout_leaves_the_statistic_s_own_bias() -> None:
    # measured: 0.23 cm along the optical axis, 0.006 deg (the statistic's noise-free bias
    # at 414 x 125); as a global shutter 10.1 cm / 0.07 deg
    err, _ = mi_from_truth(_street(noise=False), rolling_shutter_s=READOUT)
    assert np.all(np.abs(err[:3]) < 0.4) and np.all(np.abs(err[3:]) < 0.02)


def test_with_a_clock_offset_each_is_told_apart() -> None:
    # The rows' mean delay looks like a clock offset: estimated alone the offset takes it
    # (measured on six stops 38.4 ms for 20 ms behind plus 15 ms of mean row delay); with
    # the readout given, the offset is the clock's own (measured 19.8 +- 1.2 ms, the pose
    # within 0.37 cm; on ten stops 38.2, and 20.5 +- 0.8 ms)
    ds = _street(image_delay=0.02, n_scans=6)
    _, alone = mi_from_truth(ds, estimate_clock_offset=True)
    assert alone["clock_offset_ms"] > 30.0
    err, diag = mi_from_truth(ds, estimate_clock_offset=True, rolling_shutter_s=READOUT)
    offset, sigma = diag["clock_offset_ms"], diag["clock_offset_sigma_ms"]
    assert abs(offset - 20.0) < max(3.0 * sigma, 1.0) and sigma < 4.0
    assert np.all(np.abs(err[:3]) < 1.0) and np.all(np.abs(err[3:]) < 0.04)


def test_the_command_applies_it_and_so_do_overlays_and_slices(
    rolling: SimulatedDataset, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = write_dataset("scan-image", rolling.observations, tmp_path / "ds")
    out = tmp_path / "r.yaml"
    assert main(["calibrate", "mi", str(folder), f"rolling_shutter_s={READOUT}",
                 "-o", str(out)]) == 0
    assert "rolling shutter: 30.0 ms readout (each point at its image row's time)" in (
        capsys.readouterr().out)
    res = load_result(out)
    assert res.rolling_shutter_s() == READOUT
    err = se3.se3_log(res.primary.T @ se3.inverse(rolling.truth.primary.T))
    assert np.linalg.norm(err[:3]) < 0.01 and np.degrees(np.linalg.norm(err[3:])) < 0.05
    # the simulator's truth holds its readout, so overlays of the truth apply it too
    assert rolling.truth.rolling_shutter_s() == READOUT
    assert main(["evaluate", str(out), "--truth",
                 str(save_result(rolling.truth, tmp_path / "t.yaml"))]) == 0
    # overlays draw each point at its row's time: the same points the method matched
    obs = load_dataset(folder).observations
    views = obs.laser_views(res)
    pairs = prepare_pairs(obs, res.primary.T)
    rolled = pairs.with_rolling_shutter(READOUT, res.primary.T)
    k = 3
    fr = obs.frames[k]
    global_view = obs.laser_views()[k].P_sensor
    shift = np.linalg.norm(views[k].P_sensor - global_view, axis=1)
    speed = float(np.linalg.norm(fr.lidar_twist_at_image[0][:3]))
    assert 0.5 * READOUT * speed < shift.max() < 1.5 * READOUT * speed
    # the pairs keep the points near the camera's view, in order: match them by position
    a, b = int(pairs.starts[k]), int(pairs.starts[k + 1])
    idx = {tuple(np.round(p, 4)): i for i, p in enumerate(global_view.astype(np.float32))}
    pick = [idx[tuple(np.round(p, 4))] for p in pairs.P[a:b][:500]]
    np.testing.assert_allclose(rolled.P[a:b][:500], views[k].P_sensor[pick], atol=2e-5)
    html = tmp_path / "r.html"
    assert main(["report", str(out), str(folder), "--views", "1", "-o", str(html)]) == 0
    assert "a rolling shutter of 30.0 ms" in html.read_text(encoding="utf-8")
    # the JSON export says what the estimate assumed of the cameras
    assert main(["export", str(out), "--format", "json", "-o", str(tmp_path / "e.json")]) == 0
    doc = json.loads((tmp_path / "e.json").read_text())
    assert doc["rolling_shutter_s"] == READOUT and doc["rolling_shutter_estimated"] is False
    assert "rolling_shutter_sigma_s" not in doc


def test_a_second_correction_replaces_the_first(rolling: SimulatedDataset) -> None:
    T = rolling.truth.primary.T
    pairs = prepare_pairs(rolling.observations, T)
    once = pairs.with_rolling_shutter(READOUT, T)
    assert once.rolling_shutter_s == READOUT and not np.array_equal(once.P, pairs.P)
    np.testing.assert_array_equal(once.with_rolling_shutter(READOUT, T).P, once.P)
    np.testing.assert_array_equal(once.with_rolling_shutter(0.0, T).P, pairs.P)


def test_the_rows_are_the_sensor_s_own_through_its_distortion(rolling: SimulatedDataset
                                                               ) -> None:
    # The method matches undistorted images, but a rolling shutter reads the sensor's rows:
    # with a distorted camera its pairs and the overlay's views still time each point alike,
    # and differently from the undistorted image's rows
    obs = rolling.observations
    cam = obs.cameras[0]
    bent = PinholeCamera(cam.K, np.array([-0.25, 0.08, 0.0, 0.0]), cam.width, cam.height,
                         cam.frame)
    obs = dataclasses.replace(obs, cameras=(bent,))
    T = rolling.truth.primary.T
    truth = dataclasses.replace(rolling.truth, diagnostics={"rolling_shutter_s": READOUT})
    pairs = prepare_pairs(obs, T)
    rolled = pairs.with_rolling_shutter(READOUT, T)
    undistorted = dataclasses.replace(pairs, cameras=()).with_rolling_shutter(READOUT, T)
    k = 2
    a, b = int(pairs.starts[k]), int(pairs.starts[k + 1])
    view = obs.laser_views(truth)[k].P_sensor
    idx = {tuple(np.round(p, 4)): i
           for i, p in enumerate(obs.frames[k].points_for_camera(0).astype(np.float32))}
    pick = [idx[tuple(np.round(p, 4))] for p in pairs.P[a:b][:500]]
    np.testing.assert_allclose(rolled.P[a:b][:500], view[pick], atol=2e-5)
    apart = np.linalg.norm(rolled.P[a:b] - undistorted.P[a:b], axis=1)
    assert apart.max() > 5e-3  # measured 1.3 cm: k1 = -0.25 moves corner rows by ~10 px


def test_data_without_the_lidar_s_motion_are_refused(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    still = simulate_spinning_lidar(0, scene="garage", n_scans=2, width=207, height=63)
    with pytest.raises(InputFormatError, match="do not carry the lidar's motion"):
        mi_from_truth(still, rolling_shutter_s=READOUT)
    truth = dataclasses.replace(still.truth, diagnostics={"rolling_shutter_s": READOUT})
    with pytest.raises(InputFormatError, match="a rolling shutter needs the lidar's motion"):
        still.observations.laser_views(truth)
    folder = write_dataset("scan-image", still.observations, tmp_path / "ds")
    assert main(["calibrate", "mi", str(folder), "rolling_shutter_s=0.5",
                 "-o", str(tmp_path / "r.yaml")]) == 1
    err = capsys.readouterr().err.strip()
    assert "rolling_shutter_s" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "r.yaml").exists()


def test_the_renderer_exposes_each_row_from_its_own_pose() -> None:
    scene = street_scene(np.random.default_rng(0))
    cam = PinholeCamera(np.array([[120.0, 0, 51.5], [0, 120.0, 31.0], [0, 0, 1]]), np.zeros(4),
                        104, 63)
    T = se3.make_transform(np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]),
                           [0.0, 0.0, 1.6])
    still, _ = render(scene, cam, T, supersample=2)
    same, _ = render(scene, cam, np.stack([T] * cam.height), supersample=2)
    np.testing.assert_array_equal(same.pixels, still.pixels)
    # row v from 5 cm further along per row: the top row as before, the bottom one not
    rows = np.stack([T @ se3.make_transform(np.eye(3), [0.0, 0.0, 0.05 * v])
                     for v in range(cam.height)])
    rolled, _ = render(scene, cam, rows, supersample=2)
    np.testing.assert_array_equal(rolled.pixels[0], still.pixels[0])
    assert np.abs(rolled.pixels[-10:].astype(int) - still.pixels[-10:]).mean() > 1.0
    with pytest.raises(InputFormatError, match="62 row poses for an image of 63 rows"):
        render(scene, cam, rows[:-1])


@pytest.mark.parametrize("options, match", [
    ({"rolling_shutter": 0.03}, "need a moving car"),
    ({"rolling_shutter": 0.3, "speed": 5.0}, "readout time in 0..0.2 s"),
])
def test_the_simulator_refuses_a_readout_it_cannot_render(options: dict[str, Any],
                                                         match: str) -> None:
    with pytest.raises(InputFormatError, match=match):
        simulate_spinning_lidar(0, scene="garage", n_scans=2, width=207, height=63, **options)
