"""Memory does not grow with the number of cost evaluations (deliverable 8)."""

from __future__ import annotations

import gc
import tracemalloc

import numpy as np

from camlidar.costs.scan_image_cost import prepare_pairs
from camlidar.geometry import se3
from camlidar.methods.targetless import default_config, make_cost
from camlidar.sim.spinning_lidar import simulate_spinning_lidar


def test_evaluations_keep_no_memory() -> None:
    obs = simulate_spinning_lidar(0, scene="garage", n_scans=2, width=207, height=63).observations
    T = obs.nominal
    # 13 candidates (a finite-difference gradient's), as the ascent asks for them
    steps = [np.zeros(6)] + [s * e for e in np.eye(6) for s in (0.01, -0.01)]
    T13 = np.stack([se3.se3_exp(d) @ T for d in steps])
    for stat in ("mi", "edge"):
        cost = make_cost(stat, prepare_pairs(obs, T), default_config(stat), 1.0)
        for _ in range(5):  # compile, first-use buffers
            cost(T13)
        gc.collect()
        tracemalloc.start()
        try:
            before = tracemalloc.get_traced_memory()[0]
            for _ in range(100):
                v = cost(T13)
            gc.collect()
            grown = tracemalloc.get_traced_memory()[0] - before
        finally:
            tracemalloc.stop()
        assert np.all(np.isfinite(v))
        # numpy's buffers are traced: 100 evaluations of 13 candidates leave 312 bytes
        # behind; keeping even each call's 13 scores would leave 23 kB
        assert grown < 16 * 1024, (stat, grown)
