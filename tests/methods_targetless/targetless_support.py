"""Helpers shared by the targetless tests (imported by name: pytest puts this folder on the
path, as for the bag tests' support module)."""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import numpy as np
from numpy.typing import NDArray

from camlidar.geometry import se3
from camlidar.methods.registry import get_method, resolve_config
from camlidar.sim.registry import SimulatedDataset
from camlidar.sim.spinning_lidar import simulate_spinning_lidar


def mi_from_truth(ds: SimulatedDataset, **options: Any
                  ) -> tuple[NDArray[np.float64], dict[str, Any]]:
    """`mi` started at the truth without the global stage (the local peak): the (rho cm,
    phi deg) error against the truth and the result's diagnostics."""
    m = get_method("mi")
    cfg = resolve_config(m, {"global_search": False, **options})
    T_true = ds.truth.primary.T
    res = m.calibrate(dataclasses.replace(ds.observations, nominal=T_true), cfg, None)
    xi = se3.se3_log(res.primary.T @ se3.inverse(T_true))
    return np.r_[xi[:3] * 100, np.degrees(xi[3:])], dict(res.diagnostics)


def rolling_street(readout: float, image_delay: float = 0.0, noise: bool = True,
                   n_scans: int = 10) -> SimulatedDataset:
    """A street seen by a rolling shutter of ``readout`` s: ``n_scans`` stops at 2-8 m/s
    turning at up to 0.2 rad/s, 414 x 125, exact sweeps, the camera clock ``image_delay`` s
    behind. Made once per process (the tests of several files read the same streets; none
    changes them)."""
    return _rolling_street(float(readout), float(image_delay), bool(noise), int(n_scans))


@functools.cache
def _rolling_street(readout: float, image_delay: float, noise: bool,
                    n_scans: int) -> SimulatedDataset:
    noise_kw = {} if noise else {"reflectivity_noise": 0.0, "image_noise": 0.0}
    return simulate_spinning_lidar(0, scene="street", n_scans=n_scans, width=414, height=125,
                                   speed=5.0, speed_spread=3.0, yaw_rate_spread=0.2,
                                   deskewed=True, rolling_shutter=readout,
                                   image_delay=image_delay, **noise_kw)


def given_readout_from_truth(readout: float) -> tuple[NDArray[np.float64], dict[str, Any]]:
    """:func:`mi_from_truth` on ``rolling_street(readout)`` with the readout given: the
    pose error and a copy of the diagnostics (one run per process, as two files ask)."""
    err, diag = _given_readout_run(readout)
    return err.copy(), dict(diag)


@functools.cache
def _given_readout_run(readout: float) -> tuple[NDArray[np.float64], dict[str, Any]]:
    return mi_from_truth(rolling_street(readout), rolling_shutter_s=readout)
