"""The board-3d scenario: the car rig's truth, board returns, detection, dataset round trip, CLI."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from camlidar.cli.main import main
from camlidar.data.board_scan import BoardScanObservations
from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.io.dataset import load_dataset, write_dataset
from camlidar.sim.board_3d import simulate_board_3d
from camlidar.sim.registry import SimulatedDataset, get_scenario
from camlidar.sim.spinning_lidar import kitti_mount


@pytest.fixture(scope="module")
def exact() -> SimulatedDataset:
    return simulate_board_3d(5, n_views=3, range_noise=0.0, image_noise=0.0, supersample=3)


def test_truth_is_the_spinning_lidar_mount(exact: SimulatedDataset) -> None:
    T_lidar_cam0 = kitti_mount(np.random.default_rng(5))
    np.testing.assert_array_equal(exact.truth.primary.T, se3.inverse(T_lidar_cam0))
    assert exact.kind == "board-scan" and exact.truth.primary.name == "T_cam0_lidar"


def test_board_returns_lie_on_the_board(exact: SimulatedDataset) -> None:
    obs = exact.observations
    T_lidar_cam = se3.inverse(exact.truth.primary.T)
    size = np.array([1.2, 0.96])  # 7 x 5 inner corners of 0.12 m, one square of margin
    for v, T_cam_board in zip(obs.views, exact.meta["T_cam0_board"], strict=True):
        T_board_lidar = se3.inverse(T_lidar_cam @ np.asarray(T_cam_board))
        P = se3.transform_points(T_board_lidar, v.cloud.xyz)
        inside = np.all((P[:, :2] > 0.01) & (P[:, :2] < size - 0.01), axis=1)
        # Noise-free returns on the board face (the pattern sits 0.1 mm in front of it).
        assert np.sum(inside & (np.abs(P[:, 2]) < 2e-4)) > 300
        # No ray passes through the board: none crosses its plane inside the outline and
        # returns from behind it.
        o = T_board_lidar[:3, 3]
        behind = P[:, 2] < -1e-3
        t = o[2] / (o[2] - P[behind, 2])
        X = o[:2] + t[:, None] * (P[behind, :2] - o[:2])
        assert not np.any(np.all((X > 0.01) & (X < size - 0.01), axis=1))


def test_detector_finds_every_board_where_projected(exact: SimulatedDataset) -> None:
    from camlidar.sim.targets import project_corners
    from camlidar.targets.model import make_checkerboard_target

    obs = exact.observations
    b = obs.board
    target = make_checkerboard_target(rows=b.rows, cols=b.cols, square=b.square, margin=b.square)
    for v, T in zip(obs.views, exact.meta["T_cam0_board"], strict=True):
        uv, _ = project_corners(target, obs.camera, np.asarray(T))
        assert len(uv) == b.rows * b.cols
        grey = v.image.pixels
        big = cv2.resize(grey, None, fx=2.0, fy=2.0, interpolation=cv2.INTER_LINEAR)
        ok, c = cv2.findChessboardCorners(big, (b.cols, b.rows))
        assert ok
        c = (c.reshape(-1, 2) + 0.5) / 2.0 - 0.5
        # every detected corner is near one exact corner (the detector's own accuracy)
        d = np.linalg.norm(c[:, None] - uv[None], axis=2).min(axis=1)
        assert d.max() < 1.0


def test_dataset_round_trip(exact: SimulatedDataset, tmp_path: Path) -> None:
    out = write_dataset(exact.kind, exact.observations, tmp_path / "ds", truth=exact.truth)
    ds = load_dataset(out)
    assert ds.kind == "board-scan" and isinstance(ds.observations, BoardScanObservations)
    a, b = exact.observations, ds.observations
    assert b.board == a.board and b.lidar_frame == a.lidar_frame
    np.testing.assert_array_equal(b.camera.K, a.camera.K)
    for va, vb in zip(a.views, b.views, strict=True):
        np.testing.assert_array_equal(vb.cloud.xyz, va.cloud.xyz)
        np.testing.assert_array_equal(vb.image.pixels, va.image.pixels)
        assert vb.label == va.label
    assert ds.truth is not None
    np.testing.assert_array_equal(ds.truth.primary.T, exact.truth.primary.T)


def test_bad_options_raise() -> None:
    with pytest.raises(InputFormatError, match="n_views"):
        simulate_board_3d(0, n_views=0)
    with pytest.raises(InputFormatError, match="lidar"):
        simulate_board_3d(0, lidar="os1")
    with pytest.raises(InputFormatError, match="range_noise"):
        simulate_board_3d(0, range_noise=-1.0)
    assert "n_views" in {o.name for o in get_scenario("board-3d").options}


def test_cli_simulate_then_calibrate(tmp_path: Path) -> None:
    data = tmp_path / "b3d"
    res = tmp_path / "r.yaml"
    assert main(["simulate", "board-3d", "--out", str(data), "--n-views", "4",
                 "--supersample", "2", "--seed", "0"]) == 0
    assert main(["calibrate", "checkerboard-3d", str(data), "-o", str(res)]) == 0
    from camlidar.io.calibration_file import load_result

    r = load_result(res)
    truth = load_result(data / "truth.yaml")
    dT = r.primary.T @ se3.inverse(truth.primary.T)
    # 4 views at this camera's resolution: centimetres (see the method's sim tests)
    assert np.linalg.norm(dT[:3, 3]) < 0.1
    assert np.degrees(se3.rotation_angle(dT[:3, :3])) < 1.0
