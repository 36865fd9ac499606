"""checkerboard-3d on the board-3d simulator: exact, noise-free, noisy and degenerate sets."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from camlidar.data.board_scan import BoardScanObservations
from camlidar.errors import DegenerateConfigurationError, InsufficientDataError
from camlidar.geometry import se3
from camlidar.methods import checkerboard_3d
from camlidar.methods.registry import get_method, resolve_config
from camlidar.sim.board_3d import simulate_board_3d
from camlidar.sim.registry import SimulatedDataset


def _calibrate(obs: BoardScanObservations) -> Any:
    m = get_method("checkerboard-3d")
    return m.calibrate(obs, resolve_config(m, {}), None)


def _errors(res: Any, ds: SimulatedDataset) -> tuple[float, float, np.ndarray]:
    e = se3.se3_log(res.primary.T @ se3.inverse(ds.truth.primary.T))
    return float(np.linalg.norm(e[:3])), float(np.degrees(np.linalg.norm(e[3:]))), e


@pytest.fixture(scope="module")
def noise_free() -> SimulatedDataset:
    return simulate_board_3d(0, n_views=12, range_noise=0.0, image_noise=0.0)


def test_exact_camera_planes_recover_the_truth(
    noise_free: SimulatedDataset, monkeypatch: pytest.MonkeyPatch
) -> None:
    # With the camera's board planes taken from the truth, what is left is the laser side
    # (plane search, static-plane rejection, alignment, refinement): exact to rounding.
    poses = noise_free.meta["T_cam0_board"]

    def exact_plane(obs: BoardScanObservations, k: int) -> tuple[np.ndarray, float]:
        T = np.asarray(poses[k])
        n = -T[:3, 2]  # the board's z faces the camera; the plane normal points away
        return n, float(n @ T[:3, 3])

    monkeypatch.setattr(checkerboard_3d, "board_plane_camera", exact_plane)
    res = _calibrate(noise_free.observations)
    t_err, r_err, _ = _errors(res, noise_free)
    assert res.diagnostics["views_used"] == 12
    assert t_err < 1e-8 and r_err < 1e-7


def test_noise_free_recovery_is_limited_by_corner_detection(noise_free: SimulatedDataset) -> None:
    # Noise-free laser and image: the error left is the PnP planes' (OpenCV corners on a
    # 621 x 188 image, about 0.05-0.1 px off; a board 4-6 m away is 60-90 px wide, so its plane
    # offset moves by millimetres). Measured for seed 0: 14 mm / 0.16 deg, 10 of 12 views (the
    # detector misses or misplaces a corner on two, rejected); 15 views at 1242 x 375 image:
    # 3.5 mm / 0.04 deg.
    res = _calibrate(noise_free.observations)
    t_err, r_err, e = _errors(res, noise_free)
    assert res.diagnostics["views_used"] >= 10
    assert t_err < 0.025 and r_err < 0.3
    # The point-to-plane RMS is the camera planes' error alone (the laser has no noise here).
    assert 1.0 < res.diagnostics["rms_point_to_plane_mm"] < 8.0
    # The per-view covariance sees that error: the NEES is of the order of its 6 dof.
    cov = res.primary.covariance
    assert float(e @ np.linalg.solve(cov, e)) < 30.0


@pytest.mark.parametrize("seed", [1, 2])
def test_noisy_recovery(seed: int) -> None:
    # HDL-64E range noise (2 cm) and 0.01 image noise. benches/targetless_table1.py, 20 seeds
    # of 15 views: std 6.5, 9.6, 1.5 mm and 0.12, 0.06, 0.13 deg per axis, median 11 mm /
    # 0.15 deg. Scaled to 9 views the error norm's sigma is about 15 mm / 0.24 deg; these two
    # seeds end 18 mm / 0.36 deg and 20 mm / 0.25 deg. Bounds: ~2.5 and 2 of those sigmas.
    ds = simulate_board_3d(seed, n_views=9, supersample=3)
    res = _calibrate(ds.observations)
    t_err, r_err, _ = _errors(res, ds)
    assert res.diagnostics["views_used"] >= 8
    assert t_err < 0.04 and r_err < 0.5


def test_parallel_boards_are_degenerate() -> None:
    # Every board square to the camera (only rolled about its normal): normals all parallel.
    ds = simulate_board_3d(3, n_views=3, max_tilt_deg=0.0, supersample=2)
    with pytest.raises(DegenerateConfigurationError, match="tilt the board"):
        _calibrate(ds.observations)


def test_too_few_views(noise_free: SimulatedDataset) -> None:
    obs = noise_free.observations
    two = BoardScanObservations(obs.camera, obs.board, obs.views[:2], obs.lidar_frame)
    with pytest.raises(InsufficientDataError, match="at least 3"):
        _calibrate(two)
