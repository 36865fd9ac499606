"""The sweep's motion in simulation, where the truth is exact: a turn through each sweep
moves `mi`'s optimum along the optical axis (as in KITTI drive 0005's turns, docs/targetless.md
"Which frames"), and deskewing with the known motion takes it back to the truth."""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from camlidar.data.scan_image import ScanImageObservations
from camlidar.data.sweep_motion import deskew_to_forward
from camlidar.geometry import se3
from camlidar.methods.registry import get_method, resolve_config
from camlidar.sim.registry import SimulatedDataset
from camlidar.sim.spinning_lidar import simulate_spinning_lidar


def _turning_street(yaw_rate: float) -> SimulatedDataset:
    return simulate_spinning_lidar(0, scene="street", n_scans=6, width=414, height=125,
                                   reflectivity_noise=0.0, image_noise=0.0,
                                   speed=4.0, yaw_rate=yaw_rate)


def _offset(ds: SimulatedDataset, obs: ScanImageObservations) -> NDArray[np.float64]:
    """`mi`'s optimum next to the truth (a local search from it): (rho cm, phi deg)."""
    m = get_method("mi")
    cfg = resolve_config(m, {"global_search": False, "covariance": False})
    T_true = ds.truth.primary.T
    res = m.calibrate(dataclasses.replace(obs, nominal=T_true), cfg, None)
    xi = se3.se3_log(res.primary.T @ se3.inverse(T_true))
    return np.r_[xi[:3] * 100, np.degrees(xi[3:])]


def test_a_turn_through_the_sweep_shifts_the_optical_axis_and_deskew_undoes_it() -> None:
    left = _turning_street(0.19)
    assert left.meta["yaw_rate"] == 0.19
    obs = left.observations
    deskewed = dataclasses.replace(obs, frames=tuple(
        dataclasses.replace(f, cloud=deskew_to_forward(f.cloud, 4.0, 0.19, clockwise=False))
        for f in obs.frames
    ))
    right = _turning_street(-0.19)
    # measured: rho z -3.2 cm turning left, +4.3 cm turning right (the simulated sweep is
    # anticlockwise; KITTI's clockwise one gives the opposite signs); deskewed 0.004 cm /
    # 0.0014 deg (the same street without motion: 0.09 cm / 0.0015 deg)
    assert _offset(left, obs)[2] < -2.0
    assert _offset(right, right.observations)[2] > 2.0
    fixed = _offset(left, deskewed)
    assert np.all(np.abs(fixed[:3]) < 0.3) and np.all(np.abs(fixed[3:]) < 0.01)
