"""The reflectivity's local contrast of clouds that are not a spinning sweep in firing order.

Voxel-filtered, merged or sorted exports, solid-state scanners and clouds without ring
indices get the contrast on an elevation x azimuth grid (``contrast_grid`` decides, the
result's diagnostics say which grid was used); spinning sweeps keep their own grid.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from camlidar.costs.reflectivity_contrast import (
    ANGULAR_GRID,
    RING_LINES,
    SWEEP_LINES,
    ContrastGrid,
    contrast_grid,
    grid_summary,
    reflectivity_contrast,
    reflectivity_contrast_and_grid,
)
from camlidar.costs.scan_image_cost import prepare_pairs
from camlidar.data.extrinsic import Extrinsic
from camlidar.data.result import CalibrationResult
from camlidar.geometry import se3
from camlidar.io.kitti import read_kitti_raw
from camlidar.methods.registry import get_method, resolve_config
from camlidar.methods.targetless import make_cost, reflectivity_contrast_observations
from camlidar.optim.compass_search import compass_search
from camlidar.optim.pose_search import PoseChart
from camlidar.sim.spinning_lidar import draw_spinning_lidar, spinning_lidar_scene


def _shuffled(obs: Any, seed: int = 0, keep_ring: bool = False) -> Any:
    """``obs`` with each cloud's points in a seeded random order (ring dropped unless kept)."""
    rng = np.random.default_rng(seed)
    frames = []
    for fr in obs.frames:
        cl = fr.cloud
        p = rng.permutation(len(cl))
        ring = cl.ring[p] if keep_ring and cl.ring is not None else None
        inten = None if cl.intensity is None else cl.intensity[p]
        t = None if cl.time is None else cl.time[p]
        frames.append(dataclasses.replace(fr, cloud=dataclasses.replace(
            cl, xyz=cl.xyz[p], intensity=inten, ring=ring, time=t)))
    return dataclasses.replace(obs, frames=tuple(frames))


def _errors(T: np.ndarray, T_true: np.ndarray) -> tuple[float, float]:
    d = se3.se3_log(T @ se3.inverse(T_true))
    return float(np.degrees(np.linalg.norm(d[3:]))), float(np.linalg.norm(T[:3, 3] - T_true[:3, 3]))


@pytest.fixture(scope="module")
def garage_scan():  # type: ignore[no-untyped-def]
    scene = spinning_lidar_scene(3, scene="garage", n_scans=1, width=414, height=125)
    obs = draw_spinning_lidar(scene, 0).observations
    return obs.frames[0].cloud, 6.0 / float(obs.cameras[0].K[0, 0])


def test_angular_grid_agrees_with_the_sweep_grid_on_a_spinning_cloud(garage_scan) -> None:  # type: ignore[no-untyped-def]
    cl, sigma = garage_scan
    sweep = reflectivity_contrast(cl.xyz, cl.intensity, cl.ring, sigma)
    angular, grid = reflectivity_contrast_and_grid(cl.xyz, cl.intensity, cl.ring, sigma,
                                                   grid=ANGULAR_GRID)
    assert grid.kind == ANGULAR_GRID
    assert np.all((angular >= 0) & (angular <= 1)) and angular.min() == 0 and angular.max() == 1
    # Measured 0.982-0.993 (simulated garage and street sweeps at this image size), 0.970-0.991
    # on KITTI sweeps (every frame of drives 0005, 0048, two of the object split).
    assert np.corrcoef(sweep, angular)[0, 1] > 0.95


def test_order_does_not_matter_on_either_grid(garage_scan) -> None:  # type: ignore[no-untyped-def]
    cl, sigma = garage_scan
    p = np.random.default_rng(1).permutation(len(cl))
    # with ring indices the sweep grid, in any order
    c_ring = reflectivity_contrast(cl.xyz, cl.intensity, cl.ring, sigma)
    c_ring_shuffled, g = reflectivity_contrast_and_grid(cl.xyz[p], cl.intensity[p], cl.ring[p],
                                                        sigma)
    assert g.kind == RING_LINES
    np.testing.assert_allclose(c_ring_shuffled, c_ring[p], atol=1e-5)
    # without them the angular grid, the same for the storage order and a shuffle of it
    c_none, g0 = reflectivity_contrast_and_grid(cl.xyz, cl.intensity, None, sigma)
    c_none_shuffled, g1 = reflectivity_contrast_and_grid(cl.xyz[p], cl.intensity[p], None, sigma)
    assert g0.kind == g1.kind == ANGULAR_GRID
    np.testing.assert_allclose(c_none_shuffled, c_none[p], atol=1e-5)


def test_detection_picks_the_sweep_grid_for_ordered_clouds_only(garage_scan) -> None:  # type: ignore[no-untyped-def]
    cl, _ = garage_scan
    az = np.arctan2(cl.xyz[:, 1], cl.xyz[:, 0])
    ring_major = np.lexsort((az, cl.ring))
    # the simulated HDL-64E's lines are 0.5 deg apart
    half_deg = np.radians(0.5)
    rings = contrast_grid(cl.xyz, cl.ring)
    assert (rings.kind, rings.reason) == (RING_LINES, "")
    assert rings.line_spacing_rad is not None and abs(rings.line_spacing_rad - half_deg) < 1e-9
    # stored line after line (KITTI .bin order), no ring: the storage order's sweep lines
    sweep = contrast_grid(cl.xyz[ring_major], None)
    assert (sweep.kind, sweep.reason) == (SWEEP_LINES, "")
    assert sweep.line_spacing_rad is not None and abs(sweep.line_spacing_rad - half_deg) < 1e-9
    # shuffled: thousands of "lines"
    p = np.random.default_rng(0).permutation(len(cl))
    g = contrast_grid(cl.xyz[p], None)
    assert g.kind == ANGULAR_GRID and "more than a spinning lidar has" in g.reason
    # the simulator's azimuth-major storage without its rings gives two wrap-around "lines"
    # 12 deg thick: too few to be caught by their number, caught by their thickness
    g = contrast_grid(cl.xyz, None)
    assert g.kind == ANGULAR_GRID and "not laser lines" in g.reason, g
    # voxel-filtered, kept in voxel order
    vox = np.floor(cl.xyz / 0.2).astype(np.int64)
    _, first = np.unique(vox, axis=0, return_index=True)
    assert contrast_grid(cl.xyz[first], None).kind == ANGULAR_GRID
    # ... and kept in storage order: still a sweep
    assert contrast_grid(cl.xyz[ring_major][np.sort(
        np.unique(vox[ring_major], axis=0, return_index=True)[1])], None).kind == SWEEP_LINES


def test_a_non_repetitive_scanner_gets_the_angular_grid() -> None:
    # Rosette pattern over a 70 deg cone looking forward (Livox-like), points in firing
    # order, and a 6-channel "ring" (each channel covers the whole field of view).
    t = np.linspace(0.0, 40.0 * np.pi, 60000)
    rad = np.radians(35.0) * np.cos(7.3 * t)
    az, el = rad * np.cos(t), rad * np.sin(t)
    xyz = 8.0 * np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=1)
    g = contrast_grid(xyz, None)
    assert g.kind == ANGULAR_GRID and "one line" in g.reason, g
    channel = np.arange(t.size) % 6
    g6 = contrast_grid(xyz, channel)
    assert g6.kind == ANGULAR_GRID and g6.reason.startswith("ring indices give 6 lines"), g6
    # As on a sweep, the contrast cancels a smooth incidence-like factor (0.15 .. 0.95).
    albedo = np.clip(0.5 + 0.2 * np.random.default_rng(0).normal(size=t.size), 0.0, 1.0)
    factor = 0.55 + 0.3 * az / az.max() + 0.1 * el / el.max()
    sigma = np.radians(1.0)
    c_albedo = reflectivity_contrast(xyz, albedo, channel, sigma)
    c_seen = reflectivity_contrast(xyz, albedo * factor, channel, sigma)
    assert c_seen.min() == 0.0 and c_seen.max() == 1.0
    # measured: 0.578 raw, 0.005 for the contrast; 0.998 against the albedo's contrast
    assert np.corrcoef(albedo * factor, factor)[0, 1] > 0.4
    assert abs(np.corrcoef(c_seen, factor)[0, 1]) < 0.05
    assert np.corrcoef(c_seen, c_albedo)[0, 1] > 0.98


def test_grid_summary_states_the_choice() -> None:
    ang = ContrastGrid(ANGULAR_GRID, "why")
    assert grid_summary([ContrastGrid(SWEEP_LINES)] * 3) == SWEEP_LINES
    assert grid_summary([ang, ang]) == "angular grid: why"
    assert grid_summary([ang, ContrastGrid(SWEEP_LINES)]) == (
        "angular grid on 1 of 2 clouds: why; sweep lines on 1 of 2 clouds")


def test_shuffled_garage_calibrates_with_the_default_mi() -> None:
    scene = spinning_lidar_scene(1, scene="garage", n_scans=4, width=414, height=125)
    ds = draw_spinning_lidar(scene, 0)
    T_true = ds.truth.primary.T
    m = get_method("mi")
    cfg = resolve_config(m, {})
    ordered = m.calibrate(ds.observations, cfg, None)
    shuffled = m.calibrate(_shuffled(ds.observations), cfg, None)
    assert ordered.diagnostics["reflectivity_grid"] == RING_LINES
    assert shuffled.diagnostics["reflectivity_grid"].startswith("angular grid: no ring indices")
    # the CLI prints this advice; a sweep with its rings gets none (both get the few-frames
    # line of 4 scans)
    assert "ring indices" in shuffled.diagnostics["guidance"][-1]
    assert not any("ring indices" in g for g in ordered.diagnostics["guidance"])
    # ridge_scan's default (auto): on for the cloud without lines only
    assert shuffled.diagnostics["ridge_scan"] is True
    assert ordered.diagnostics["ridge_scan"] is False
    rot, trans = _errors(shuffled.primary.T, T_true)
    rot0, trans0 = _errors(ordered.primary.T, T_true)
    # Measured here: shuffled 0.033 deg / 0.27 cm, ordered 0.031 deg / 0.27 cm (the ridge
    # scan found no higher point on this garage: the same pose with ridge_scan=false); with
    # 5 scans, before the final search along the information's axes, garages 1-3: shuffled
    # 0.014-0.033 deg / 0.10-0.20 cm, ordered 0.010-0.039 deg / 0.05-0.24 cm; streets 1-3
    # shuffled 0.021-0.082 deg / 0.3-2.0 cm.
    assert rot < 0.1 and trans < 0.01, (rot, trans)
    assert abs(rot - rot0) < 0.05 and abs(trans - trans0) < 0.005, (rot, trans, rot0, trans0)
    # The ridge scan stayed put, so the peak fit took the top of its fit: one evaluation
    # more than without the peak fit, not a new fit's 482.
    no_fit = m.calibrate(_shuffled(ds.observations), resolve_config(m, {"peak_fit": False}),
                         None)
    assert shuffled.diagnostics["peak_fit"] is True
    extra = shuffled.diagnostics["evaluations"] - no_fit.diagnostics["evaluations"]
    assert extra in (0, 1), extra


DRIVE = "kitti_raw_2011_09_26_drive_0005_deepak3994"


def test_shuffled_kitti_frames_keep_the_objective_peak(shared_data: Path) -> None:
    # Shuffled KITTI sweeps (no ring, storage order lost) get the angular grid, and contrast
    # MI keeps its peak: a compass search from the reference ends where it ends on the
    # ordered sweeps (measured 0.018 deg / 0.46 cm apart; both about 3.3 cm from the
    # reference, the offset of the ordered data's peak).
    folder = shared_data / DRIVE
    if not folder.is_dir():
        pytest.skip(f"{folder} is missing")
    ordered = read_kitti_raw(folder, {"cameras": "2", "frames": "0:20:2"})
    T_ref = ordered.nominal
    cfg = resolve_config(get_method("mi"), {})
    fr = ordered.frames[0].cloud
    sigma = float(cfg["contrast_px"]) / float(ordered.cameras[0].K[0, 0])
    assert contrast_grid(fr.xyz, fr.ring).kind == SWEEP_LINES
    # measured 0.970-0.989 over the drive's 22 frames
    assert np.corrcoef(reflectivity_contrast(fr.xyz, fr.intensity, None, sigma),
                       reflectivity_contrast(fr.xyz, fr.intensity, None, sigma,
                                             grid=ANGULAR_GRID))[0, 1] > 0.95
    peaks = []
    for obs in (ordered, _shuffled(ordered)):
        grids: list[ContrastGrid] = []
        obs_c = reflectivity_contrast_observations(obs, cfg, grids)
        # the histogram cost does not use the edge weights: skip the slow vertical ones
        cost = make_cost("mi", prepare_pairs(obs_c, T_ref, vertical_edges=False), cfg, 0.0)
        chart = PoseChart(T_ref)
        peaks.append((chart.transform(compass_search(cost, chart, start_step=2.0,
                                                     min_step=0.1).s), grids))
    assert {g.kind for g in peaks[0][1]} == {SWEEP_LINES}
    assert {g.kind for g in peaks[1][1]} == {ANGULAR_GRID}
    rot, trans = _errors(peaks[1][0], peaks[0][0])
    assert rot < 0.1 and trans < 0.015, (rot, trans)
    rot, trans = _errors(peaks[1][0], T_ref)
    assert rot < 0.5 and trans < 0.05, (rot, trans)


def test_shuffled_kitti_frames_calibrate_with_the_default_mi(shared_data: Path) -> None:
    # The whole default method on shuffled sweeps (angular contrast grid, angular edge
    # weights, and so the ridge scan), from the seventh +-10 cm / +-5 deg start of
    # benches/targetless.py (rng 2024), the one of its ten that the final search without the
    # ridge scan left outside 0.2 deg / 3 cm. Measured: 0.064 deg / 1.6 cm off the reference,
    # the statistic 0.004882; with ridge_scan=false 0.109 deg / 3.1 cm, 0.004673 (mostly
    # rho_y, -2.8 against -1.2 cm). Over the ten starts 10 / 10 within 0.2 deg / 3 cm, 9 / 10
    # with ridge_scan=false (ordered sweeps, where it stays off: 9 / 10).
    folder = shared_data / DRIVE
    if not folder.is_dir():
        pytest.skip(f"{folder} is missing")
    obs = _shuffled(read_kitti_raw(folder, {"cameras": "2", "frames": "0:20:2"}))
    T_ref = obs.nominal
    rng = np.random.default_rng(2024)
    starts = [se3.se3_exp(np.r_[rng.uniform(-0.1, 0.1, 3), np.radians(rng.uniform(-5, 5, 3))])
              @ T_ref for _ in range(7)]
    guess = CalibrationResult("guess", (Extrinsic(starts[6], obs.rig_frame, obs.lidar_frame),))
    m = get_method("mi")
    res = m.calibrate(obs, resolve_config(m, {}), guess)
    off = m.calibrate(obs, resolve_config(m, {"ridge_scan": False}), guess)
    assert res.diagnostics["reflectivity_grid"].startswith(ANGULAR_GRID)
    assert res.diagnostics["ridge_scan"] is True and off.diagnostics["ridge_scan"] is False
    rot, trans = _errors(res.primary.T, T_ref)
    assert rot < 0.1 and trans < 0.022, (rot, trans)
    rot_off, trans_off = _errors(off.primary.T, T_ref)
    assert trans_off > 0.027, (rot_off, trans_off)
    # the scan found a higher point of the same statistic, not another objective
    assert res.diagnostics["cost"] > off.diagnostics["cost"] + 1e-4
