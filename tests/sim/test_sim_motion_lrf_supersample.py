"""motion-lrf's ``supersample`` option: k x k rays per pixel, averaged."""

from __future__ import annotations

import numpy as np
import pytest

from camlidar.errors import InputFormatError
from camlidar.sim.motion_lrf import simulate_motion_lrf
from camlidar.sim.registry import get_scenario


def _grey(ds):  # type: ignore[no-untyped-def]
    return np.array([img.pixels for img in ds.observations.images], dtype=np.float64)


def _total_variation(g: np.ndarray) -> float:
    """Mean absolute difference of neighbouring pixels, grey levels (texture detail)."""
    return float(np.mean(np.abs(np.diff(g, axis=-1))) + np.mean(np.abs(np.diff(g, axis=-2))))


@pytest.fixture(scope="module")
def pair() -> tuple:  # type: ignore[type-arg]
    return (simulate_motion_lrf(seed=2, steps=3),
            simulate_motion_lrf(seed=2, steps=3, supersample=1),
            simulate_motion_lrf(seed=2, steps=3, supersample=2))


def test_supersample_one_is_the_default_bit_for_bit(pair: tuple) -> None:  # type: ignore[type-arg]
    default, one, _ = pair
    assert np.array_equal(_grey(default), _grey(one))
    assert np.array_equal(default.observations.laser_motions, one.observations.laser_motions)


def test_supersample_two_changes_only_the_images(pair: tuple) -> None:  # type: ignore[type-arg]
    one, two = pair[1], pair[2]
    g1, g2 = _grey(one), _grey(two)
    assert not np.array_equal(g1, g2)
    # Same scene, poses, noise draws: the images agree but for the texture's finest detail
    # (within a grey level on average; brightness the same).
    assert np.mean(np.abs(g1 - g2)) < 2.0
    assert abs(g1.mean() - g2.mean()) < 0.2
    # Averaging over the pixel removes detail that point sampling aliases into the image.
    assert _total_variation(g2) < 0.97 * _total_variation(g1)
    # The random stream does not depend on k: scans and motions are the same draws.
    o1, o2 = one.observations, two.observations
    assert np.array_equal(o1.camera_motions, o2.camera_motions)
    assert np.array_equal(o1.laser_motions, o2.laser_motions)
    assert np.array_equal(o1.odometry.T_world_body, o2.odometry.T_world_body)
    assert all(np.array_equal(a.ranges, b.ranges) for a, b in zip(o1.scans, o2.scans,
                                                                    strict=True))


@pytest.mark.parametrize("bad", [0, -1, 2.5, True, "2", float("nan")])
def test_supersample_not_a_whole_number_above_zero_raises(bad: object) -> None:
    with pytest.raises(InputFormatError, match="supersample"):
        simulate_motion_lrf(seed=0, steps=3, images=False, supersample=bad)  # type: ignore[arg-type]


def test_supersample_is_a_scenario_option() -> None:
    opts = {o.name: o for o in get_scenario("motion-lrf").options}
    assert opts["supersample"].type is int and opts["supersample"].default == 1
