"""The differential method's fine scales: ``[3, 2, 1]`` (the finest fit from every coarser
one) and the default ``[3, 1.5]``.

The start is where the global stage ended on the benchmark's complex room with good texture
(benches/motion_differential.py, the 15 deg start that the earlier default fine scales
``[3, 1]`` miss): 0.32 deg and 2 cm off the truth. From there Levenberg–Marquardt at 1 px started
from the 3 px result stops in a local minimum of higher cost (objective 981 against 864,
0.66 deg and 19 mm from the minimum reached from the true rotation): at 1 px that minimum's
basin is only a few tenths of a degree wide, narrower than what the 3 px fit leaves. Started
from the 2 px result it reaches it, and the lower objective picks that one. The default fine
scale of 1.5 px ends next to its own minimum from the truth, started from the 3 px result directly.
"""

from __future__ import annotations

import numpy as np
import pytest

from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.methods.motion_differential import DEFAULTS, build_problem, solve_differential


@pytest.fixture(scope="module")
def room():
    from camlidar.sim.motion_lrf import simulate_motion_lrf

    # The benchmark's scene: image noise, 0.05 deg / 2 mm noise on the given laser motions.
    return simulate_motion_lrf(seed=11, motion="general", steps=9, rate_hz=3.0,
                               complexity="complex", texture="good")


def _missed_start(X):
    """Where the global stage ended from the 15 deg start that ``sigmas=[3, 1]`` misses."""
    return se3.make_transform(
        se3.so3_exp(np.radians([-0.2859, -0.0073, -0.1375])) @ X[:3, :3],
        X[:3, 3] + [-0.0053, 0.0138, 0.0135])


def test_finest_fit_from_two_pixels_escapes_the_higher_minimum(room):
    cfg = {**DEFAULTS, "motion": "given", "global_sigmas": [], "multistart_deg": [],
           "sigmas": [3.0, 2.0, 1.0]}
    problem = build_problem(room.observations, cfg)
    X = room.truth.primary.T
    start = _missed_start(X)
    T, _, d = solve_differential(problem, start, cfg)
    assert cfg["finest_from_every_scale"]
    # Both local minima are found; the lower one, reached from 2 px, is kept (measured
    # objectives 864.3 from 2 px, 980.5 from 3 px).
    assert d["finest_start_sigmas"] == [2.0, 3.0]
    c2, c3 = d["finest_costs"]
    assert c3 > c2 + 50.0 and d["finest_start_sigma"] == 2.0 and d["cost"] == c2
    # The reference: the minimum reached from the true rotation (the benchmark's definition
    # of convergence), same translation offset; from there the 2 px result alone suffices.
    T_ref, _, d_ref = solve_differential(problem, se3.make_transform(X[:3, :3], start[:3, 3]),
                                         {**cfg, "finest_from_every_scale": False})
    # Measured 0.000 deg / 0.0 mm from it, objective 864.3 at both.
    assert np.degrees(se3.rotation_angle(T[:3, :3] @ T_ref[:3, :3].T)) < 0.05
    assert np.linalg.norm(T[:3, 3] - T_ref[:3, 3]) < 0.002
    assert abs(d["cost"] - d_ref["cost"]) < 1.0


def test_default_fine_scale_reaches_the_minimum_that_one_pixel_misses(room):
    cfg = {**DEFAULTS, "motion": "given", "global_sigmas": [], "multistart_deg": []}
    assert cfg["sigmas"] == [3.0, 1.5]
    problem = build_problem(room.observations, cfg)
    X = room.truth.primary.T
    start = _missed_start(X)
    T, _, d = solve_differential(problem, start, cfg)
    T_ref, _, d_ref = solve_differential(problem, se3.make_transform(X[:3, :3], start[:3, 3]),
                                         cfg)
    # Measured 0.19 deg / 15 mm from the minimum reached from the true rotation (objective
    # 759.7 against 759.2: a neighbouring shallow minimum, inside the benchmark's 0.25 deg /
    # 25 mm); the 1 px fit from the same 3 px result ends 0.67 deg / 18 mm off its reference
    # (objective 981 against 864, see the test above).
    assert np.degrees(se3.rotation_angle(T[:3, :3] @ T_ref[:3, :3].T)) < 0.25
    assert np.linalg.norm(T[:3, 3] - T_ref[:3, 3]) < 0.025
    assert abs(d["cost"] - d_ref["cost"]) < 1.0
    # The minimum from the truth is nearer the truth than the 1 px one (measured
    # 0.99 deg / 22 mm against 1.06 deg / 26 mm).
    assert np.degrees(se3.rotation_angle(T_ref[:3, :3] @ X[:3, :3].T)) < 1.03
    assert np.linalg.norm(T_ref[:3, 3] - X[:3, 3]) < 0.024


def test_bad_finest_restart_angle_is_named(room):
    cfg = {**DEFAULTS, "motion": "given", "finest_restarts_deg": [0.5, 0.0]}
    with pytest.raises(InputFormatError, match="finest_restarts_deg"):
        solve_differential(build_problem(room.observations, cfg), room.truth.primary.T, cfg)
