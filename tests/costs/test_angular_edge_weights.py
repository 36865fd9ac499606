"""Range-discontinuity weights of clouds without laser lines, and their pairs' order."""

from __future__ import annotations

import dataclasses

import numpy as np

from camlidar.costs.laser_lines import ANGULAR_GRID, SWEEP_LINES, angular_order, contrast_grid
from camlidar.costs.scan_image_cost import (
    angular_edge_weights,
    prepare_pairs,
    range_edge_weights,
)
from camlidar.sim.spinning_lidar import draw_spinning_lidar, spinning_lidar_scene


def _box_in_front_of_a_wall() -> tuple[np.ndarray, np.ndarray]:
    """A full sweep stored line after line: 16 lines 1 deg apart, 0.5 deg azimuth steps;
    everything 10 m away but a box at 5 m over azimuth -5..5 deg, elevation -3..3 deg."""
    el = np.radians(np.arange(-8, 8) + 0.5)
    az = np.radians(np.arange(-360, 360) * 0.5 + 0.25)
    E, A = np.meshgrid(el, az, indexing="ij")
    box = (np.abs(A) < np.radians(5.0)) & (np.abs(E) < np.radians(3.0))
    r = np.where(box, 5.0, 10.0)
    d = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], axis=-1)
    return (d * r[..., None]).reshape(-1, 3), box.reshape(-1)


def test_on_a_regular_sweep_the_angular_neighbours_are_the_lines() -> None:
    P, box = _box_in_front_of_a_wall()
    assert contrast_grid(P, None).kind == SWEEP_LINES
    w_lines = range_edge_weights(P)
    w_angular = angular_edge_weights(P)
    # Same neighbours on a regular grid: the same weights, exactly.
    np.testing.assert_array_equal(w_angular, w_lines)
    # The box's outline carries them, each a jump of 5 m (weight 5 ** 0.5): its 6 rows'
    # two ends and its 20 columns' top and bottom.
    on = w_angular > 0
    assert np.all(box[on]) and on.sum() == 2 * 6 + 2 * 20 - 4
    np.testing.assert_allclose(w_angular[on], np.sqrt(5.0), rtol=1e-6)


def test_shuffled_the_weights_follow_the_points() -> None:
    P, _ = _box_in_front_of_a_wall()
    p = np.random.default_rng(0).permutation(P.shape[0])
    assert contrast_grid(P[p], None).kind == ANGULAR_GRID
    # range_edge_weights sends a cloud without lines to the angular neighbours
    np.testing.assert_array_equal(range_edge_weights(P[p]), range_edge_weights(P)[p])
    np.testing.assert_array_equal(angular_edge_weights(P[p]), angular_edge_weights(P)[p])


def test_angular_order_is_a_permutation_that_forgets_the_storage_order() -> None:
    P, _ = _box_in_front_of_a_wall()
    p = np.random.default_rng(1).permutation(P.shape[0])
    o, o_shuffled = angular_order(P), angular_order(P[p])
    assert np.array_equal(np.sort(o), np.arange(P.shape[0]))
    np.testing.assert_array_equal(P[o], P[p][o_shuffled])


def test_pairs_of_a_shuffled_cloud_do_not_depend_on_its_order() -> None:
    scene = spinning_lidar_scene(2, scene="garage", n_scans=1, width=414, height=125)
    ds = draw_spinning_lidar(scene, 0)
    obs, T = ds.observations, ds.truth.primary.T
    cl = obs.frames[0].cloud
    pairs = []
    for seed in (0, 1):
        p = np.random.default_rng(seed).permutation(len(cl))
        shuffled = dataclasses.replace(cl, xyz=cl.xyz[p], intensity=cl.intensity[p], ring=None)
        o = dataclasses.replace(obs, frames=(dataclasses.replace(obs.frames[0],
                                                                 cloud=shuffled),))
        pp = prepare_pairs(o, T)
        # `source` indexes the cloud as it was stored
        np.testing.assert_array_equal(pp.intensity, shuffled.intensity[pp.source])
        np.testing.assert_array_equal(pp.P, shuffled.xyz[pp.source].astype(np.float32))
        pairs.append(pp)
    a, b = pairs
    np.testing.assert_array_equal(a.P, b.P)
    np.testing.assert_array_equal(a.intensity, b.intensity)
    np.testing.assert_array_equal(a.weight, b.weight)
    assert a.weight.max() > 0
