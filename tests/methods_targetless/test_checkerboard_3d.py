"""checkerboard-3d on the CMU LCCT sample (15 views) against the toolbox's own result."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from camlidar.data.board_scan import BoardScanObservations
from camlidar.errors import DegenerateConfigurationError, InputFormatError, InsufficientDataError
from camlidar.geometry import se3
from camlidar.io.dataset import load_dataset
from camlidar.methods.registry import get_method, resolve_config

# sample_results/Laser_Cam_calib_2.m: X_cam = R X_laser + t.
R_REF = np.array(
    [
        [-0.523899, 0.851678, -0.013232],
        [0.117787, 0.057052, -0.991399],
        [-0.843597, -0.520951, -0.130206],
    ]
)
T_REF = np.array([-0.194578, 0.032626, -0.093925])


@pytest.fixture(scope="module")
def lcct(shared_data: Path) -> BoardScanObservations:
    ds = load_dataset(shared_data / "cmu_lcct_zhixy")
    assert ds.kind == "board-scan"
    return ds.observations


def test_matches_toolbox_result(lcct: BoardScanObservations) -> None:
    m = get_method("checkerboard-3d")
    res = m.calibrate(lcct, resolve_config(m, {}), None)
    T = res.primary.T
    assert res.primary.name == "T_cam0_lidar" and res.diagnostics["views_used"] == 15
    # Measured: 0.50 deg / 21 mm from the toolbox result, with the same 4.5 mm RMS
    # point-to-plane fit on the board points as the toolbox's own transform.
    assert se3.rotation_angle(T[:3, :3] @ R_REF.T) < np.radians(1.0)
    assert np.linalg.norm(T[:3, 3] - T_REF) < 0.04
    assert res.diagnostics["rms_point_to_plane_mm"] < 6.0
    assert res.primary.covariance is not None


def test_too_few_or_parallel_views(lcct: BoardScanObservations) -> None:
    m = get_method("checkerboard-3d")
    two = BoardScanObservations(lcct.camera, lcct.board, lcct.views[3:5], lcct.lidar_frame)
    with pytest.raises(InsufficientDataError, match="at least 3"):
        m.calibrate(two, resolve_config(m, {}), None)
    same = BoardScanObservations(lcct.camera, lcct.board, (lcct.views[3],) * 3, lcct.lidar_frame)
    # One view repeated: a single static plane everywhere, nothing left for the board.
    with pytest.raises((InsufficientDataError, DegenerateConfigurationError)):
        m.calibrate(same, resolve_config(m, {}), None)


@pytest.mark.parametrize("bad, words", [
    ({"ransac_threshold_m": 0.0}, "ransac_threshold_m"),
    ({"ransac_threshold_m": -1.0}, "ransac_threshold_m"),
    ({"ransac_iterations": 0}, r"ransac_iterations: expected a value in \[1, 10000\]"),
    ({"points_per_view": 2}, r"points_per_view: expected a value in \[3, inf\)"),
    ({"seed": -1}, "seed"),
])
def test_bad_options_are_refused(lcct: BoardScanObservations, bad: dict[str, float],
                                 words: str) -> None:
    m = get_method("checkerboard-3d")
    with pytest.raises(InputFormatError, match=words):
        m.calibrate(lcct, {**resolve_config(m, {}), **bad}, None)
