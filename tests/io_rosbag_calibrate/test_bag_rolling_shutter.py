"""A rolling-shutter camera in a ROS bag: the command deskews each sweep with the base's
odometry, takes the lidar's velocity from it, and with ``rolling_shutter_s`` takes each point
at the time its image row was exposed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from bag_calibrate_support import CLOUD, ODOM, cam_topics, straight_drive_bag
from numpy.typing import NDArray

from camlidar.cli.main import main
from camlidar.data.result import CalibrationResult
from camlidar.geometry import se3
from camlidar.io.calibration_file import load_result
from camlidar.sim.registry import SimulatedDataset


@pytest.fixture(scope="module")
def drive(tmp_path_factory: pytest.TempPathFactory) -> tuple[SimulatedDataset, Path]:
    """The drive, every image read out over 30 ms, and its bag (both tests read it)."""
    return straight_drive_bag(tmp_path_factory.mktemp("drive") / "run", rolling_shutter=0.03)


def _calibrate_drive(drive: tuple[SimulatedDataset, Path], tmp_path: Path, *options: str
                     ) -> tuple[CalibrationResult, NDArray[np.float64]]:
    """``camlidar calibrate mi`` with ``options`` on the drive's bag read with odometry: the
    result and its (rho, phi) error against the truth."""
    ds, bag = drive
    out = tmp_path / "r.yaml"
    assert main(["calibrate", "mi", str(bag), *options, "--camera-topic", cam_topics(0)[0],
                 "--lidar-topic", CLOUD, "--odometry-topic", ODOM, "-o", str(out)]) == 0
    res = load_result(out)
    return res, se3.se3_log(res.primary.T @ se3.inverse(ds.truth.primary.T))


def test_a_rolling_shutter_from_a_bag(drive: tuple[SimulatedDataset, Path], tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    # The whole path: a drive at 2-8 m/s (each stop its own speed), the sweeps in firing
    # order with Velodyne's time field, the base's odometry, every image read out over 30
    # ms from its top row (the simulator's rolling_shutter). Measured: the pose within
    # (0.49, 0.13, 0.12) cm / 0.024 deg of the truth; taken as a global shutter, the
    # benchmark's streets end 8-13 cm off, mostly along the optical axis
    # (benches/rolling_shutter.py).
    _, err = _calibrate_drive(drive, tmp_path, "rolling_shutter_s=0.03")
    assert "rolling shutter: 30.0 ms readout" in capsys.readouterr().out
    assert np.linalg.norm(err[:3]) < 0.01 and np.degrees(np.linalg.norm(err[3:])) < 0.05


def test_the_readout_estimated_from_a_bag(drive: tuple[SimulatedDataset, Path],
                                          tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    # The same drive, the readout not given: estimate_rolling_shutter finds it with the
    # pose, from the velocities the odometry gives at the images. Measured: 30.3 +- 2.3 ms,
    # the pose (0.49, -0.03, 0.17) cm / 0.025 deg from the truth. The global stage matters:
    # without it (global_search=false, from the bag's nominal) the readout came out at
    # 50.7 +- 2.4 ms.
    res, err = _calibrate_drive(drive, tmp_path, "estimate_rolling_shutter=true")
    estimate = res.rolling_shutter_estimate_ms()
    assert estimate is not None and estimate[1] is not None
    assert f"rolling shutter: {estimate[0]:.1f} +- {estimate[1]:.1f} ms readout, estimated" in (
        capsys.readouterr().out)
    assert abs(estimate[0] - 30.0) < 3.0 * estimate[1] and estimate[1] < 4.0
    assert np.linalg.norm(err[:3]) < 0.01 and np.degrees(np.linalg.norm(err[3:])) < 0.05
