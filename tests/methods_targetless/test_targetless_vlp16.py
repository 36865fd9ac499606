"""mi on a simulated 16-line head (VLP-16: lines 2 deg apart), with and without ring indices."""

from __future__ import annotations

import dataclasses

import numpy as np

from camlidar.geometry import se3
from camlidar.methods.registry import get_method, resolve_config
from camlidar.methods.targetless import sparse_lines_levels
from camlidar.sim.spinning_lidar import simulate_spinning_lidar

# Three times the per-axis sample std of 40 trials at 10 scans (docs/targetless.md, "A 16-line
# head": rho 1.7, 3.4, 1.9 mm, phi 0.018, 0.006, 0.008 deg; the largest is rho_y / phi_x, the
# coupled translation-down / pitch ridge).
BOUND_MM = np.array([5.2, 10.3, 5.8])
BOUND_DEG = np.array([0.054, 0.018, 0.024])


def test_sixteen_lines_with_and_without_rings() -> None:
    ds = simulate_spinning_lidar(1, scene="street", n_scans=10, width=414, height=125,
                                 lidar="vlp16")
    obs = ds.observations
    # The simulator stores a sweep in firing order, column by column (16 lasers a firing),
    # so without rings its storage order gives no laser lines: the angular neighbourhoods
    # take over.
    no_rings = dataclasses.replace(obs, frames=tuple(
        dataclasses.replace(f, cloud=dataclasses.replace(f.cloud, ring=None)) for f in obs.frames))
    m = get_method("mi")
    for data, grid in ((obs, "ring lines"), (no_rings, "angular grid")):
        res = m.calibrate(data, resolve_config(m, {}), None)  # from the 5 cm / 2 deg nominal
        assert str(res.diagnostics["reflectivity_grid"]).startswith(grid)
        # 2 deg between lines is 8.4 px here: the default blur levels are kept
        assert "blur_levels_px" not in res.diagnostics
        if grid == "ring lines":
            assert abs(res.diagnostics["line_spacing_px"] - 8.44) < 0.05
        assert res.diagnostics["peak_fit"] is True  # auto: the lines lie close enough
        xi = se3.se3_log(res.primary.T @ se3.inverse(ds.truth.primary.T))
        assert np.all(np.abs(xi[:3]) * 1000 < BOUND_MM), xi
        assert np.all(np.abs(np.degrees(xi[3:])) < BOUND_DEG), xi


def test_lines_far_apart_in_a_large_image_get_coarse_blur_levels() -> None:
    # 1242 x 375: the lines lie 25 px apart, so the search starts with blur levels of a
    # half and a quarter of that. Bounds: three times the 40-trial sample std at 10 scans
    # (docs/targetless.md: 1.6, 2.5, 1.1 mm / 0.011, 0.004, 0.006 deg), times sqrt(10 / 6).
    ds = simulate_spinning_lidar(1, scene="street", n_scans=6, width=1242, height=375,
                                 lidar="vlp16")
    m = get_method("mi")
    res = m.calibrate(ds.observations, resolve_config(m, {}), None)
    assert abs(res.diagnostics["line_spacing_px"] - 25.38) < 0.05
    assert res.diagnostics["blur_levels_px"] == [12.7, 6.3, 1.0, 0.0]
    # and the estimate stays the search's end (option peak_fit, auto; docs/targetless.md "The fitted
    # peak": here the fitted top lay 2 mm out along the ridge)
    assert res.diagnostics["peak_fit"] is False
    xi = se3.se3_log(res.primary.T @ se3.inverse(ds.truth.primary.T))
    assert np.all(np.abs(xi[:3]) * 1000 < [6.3, 9.7, 4.2]), xi
    assert np.all(np.abs(np.degrees(xi[3:])) < [0.043, 0.016, 0.023]), xi
    # with the option off the levels stay as given
    off = m.calibrate(ds.observations, resolve_config(
        m, {"sparse_lines_blur": False, "global_search": False}), None)
    assert "blur_levels_px" not in off.diagnostics


def test_sparse_lines_levels_scale_with_the_spacing() -> None:
    assert sparse_lines_levels(25.38) == [12.7, 6.3]  # VLP-16 at 1242 x 375
    assert sparse_lines_levels(16.92) == [8.5, 4.2]  # HDL-32E at 1242 x 375
    # a long lens on a sparse head: no level above the largest blur a user may set
    assert sparse_lines_levels(900.0) == [100.0, 100.0]
    assert sparse_lines_levels(300.0) == [100.0, 75.0]
