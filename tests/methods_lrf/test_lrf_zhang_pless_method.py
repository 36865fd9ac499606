"""Zhang & Pless baseline, the lrf-target dataset files, and the TAPAS real recording."""

from __future__ import annotations

import numpy as np
import pytest

from camlidar.data.lrf_target import LrfTargetObservations
from camlidar.errors import InputFormatError, InsufficientDataError
from camlidar.eval.errors import rotation_error_deg, translation_error_m
from camlidar.io.dataset import load_dataset, write_dataset
from camlidar.methods.lrf_vtarget import DEFAULTS as V_DEFAULTS
from camlidar.methods.lrf_vtarget import vtarget_calibrate
from camlidar.methods.lrf_zhang_pless import DEFAULTS, zhang_pless_calibrate
from camlidar.sim.lrf_targets import (
    default_camera,
    default_rig,
    random_target_poses,
    simulate_target_observations,
)
from camlidar.targets.model import make_checkerboard_target, make_vtarget

CAM, T_TRUE = default_camera(), default_rig()
BOARD = make_checkerboard_target()


def _obs(seed: int, n: int, laser: float, pixel: float) -> LrfTargetObservations:
    rng = np.random.default_rng(seed)
    poses = random_target_poses(rng, n, BOARD, CAM, T_TRUE)
    return simulate_target_observations(BOARD, CAM, T_TRUE, poses, laser, pixel, rng)


def test_noise_free_recovery_and_too_few_views() -> None:
    res = zhang_pless_calibrate(_obs(1, 6, 0.0, 0.0), DEFAULTS)
    assert rotation_error_deg(res.primary.T, T_TRUE) < 1e-8
    assert translation_error_m(res.primary.T, T_TRUE) < 1e-8
    with pytest.raises(InsufficientDataError, match="at least 5 board planes"):
        zhang_pless_calibrate(_obs(2, 3, 0.0, 0.0), DEFAULTS)
    for bad in (-5, [10, -10], [0, 270], ["a", 1]):
        with pytest.raises(InputFormatError, match="bearing_window_deg"):
            zhang_pless_calibrate(_obs(1, 6, 0.0, 0.0), {**DEFAULTS, "bearing_window_deg": bad})


def test_dataset_round_trip_gives_the_same_calibration(tmp_path) -> None:
    rng = np.random.default_rng(4)
    t = make_vtarget()
    poses = random_target_poses(rng, 2, t, CAM, T_TRUE)
    obs = simulate_target_observations(t, CAM, T_TRUE, poses, 0.003, 0.5, rng)
    out = write_dataset("lrf-target", obs, tmp_path / "ds")
    ds = load_dataset(out)
    assert ds.kind == "lrf-target"
    back = ds.observations
    for a, b in zip(obs.snapshots, back.snapshots, strict=True):
        assert np.array_equal(a.scan.ranges, b.scan.ranges, equal_nan=True)
        assert np.array_equal(a.corners_uv, b.corners_uv)
    r1 = vtarget_calibrate(obs, V_DEFAULTS).primary.T
    r2 = vtarget_calibrate(back, V_DEFAULTS).primary.T
    assert np.array_equal(r1, r2)
    # a folder that already holds data is refused, nothing overwritten
    with pytest.raises(InputFormatError):
        write_dataset("lrf-target", obs, out)


def test_tapas_real_data_self_consistency(shared_data) -> None:
    ds = load_dataset(shared_data / "tapas_hokuyo_2d_lrf_camera")
    obs = ds.observations
    assert ds.kind == "lrf-target" and len(obs.snapshots) == 14
    res = zhang_pless_calibrate(obs, DEFAULTS)
    d = res.diagnostics
    assert d["snapshots_used"] == 14 and d["converged"]
    # measured: laser RMS 6.1 mm (Hokuyo ~1 cm class), corner RMS 0.77 px
    assert d["laser_rms_m"] < 0.009
    assert d["corner_rms_px"] < 1.2
    C = res.primary.covariance
    assert C is not None and np.all(np.isfinite(C)) and np.all(np.linalg.eigvalsh(C) > 0)
    # physically: the LRF about 0.6 m in front of and 0.28 m below the camera (camera y down)
    t = res.primary.t
    assert 0.2 < t[1] < 0.35 and 0.45 < t[2] < 0.7
    # leave-one-view-out spread, measured 0.33 deg / 3.6 mm; asserted with margin (4 views)
    T = res.primary.T
    for i in (0, 4, 9, 13):
        sub = LrfTargetObservations(
            obs.camera, obs.target,
            tuple(s for j, s in enumerate(obs.snapshots) if j != i),
            obs.pixel_sigma, obs.range_sigma,
        )
        Ti = zhang_pless_calibrate(sub, DEFAULTS).primary.T
        assert rotation_error_deg(Ti, T) < 0.6
        assert translation_error_m(Ti, T) < 0.007
