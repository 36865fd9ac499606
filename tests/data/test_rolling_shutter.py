"""Rolling-shutter geometry (camlidar.data.rolling_shutter) against independent references:
the SE(3) exponential point by point, and each point's row time solved by root finding."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from camlidar.data.rolling_shutter import (
    move_by_twist,
    points_at_row_times,
    readout_option,
    row_delays,
)
from camlidar.errors import InputFormatError
from camlidar.geometry import se3


@pytest.mark.parametrize("twist", [
    [5.0, 0.0, 0.0, 0.0, 0.0, 0.2],    # a car turning left
    [0.3, -1.2, 0.4, 0.5, -0.7, 0.9],  # any motion
    [4.0, 1.0, 0.0, 0.0, 0.0, 0.0],    # no rotation: the closed form's 0 / 0
    [4.0, 1.0, 0.0, 3e-6, 0.0, 0.0],   # a rotation small enough for the series
])
def test_each_point_moves_by_the_exponential_of_its_own_delay(twist: list[float]) -> None:
    rng = np.random.default_rng(3)
    P = rng.normal(0.0, 10.0, (200, 3))
    dt = rng.uniform(-0.06, 0.06, 200)
    want = np.array([(se3.se3_exp(-t * np.asarray(twist)) @ np.r_[p, 1.0])[:3]
                     for p, t in zip(P, dt, strict=True)])
    np.testing.assert_allclose(move_by_twist(P, twist, dt), want, rtol=0, atol=1e-12)
    # one delay for all points
    np.testing.assert_allclose(move_by_twist(P, twist, 0.02),
                               se3.transform_points(se3.se3_exp(-0.02 * np.asarray(twist)), P),
                               rtol=0, atol=1e-12)


def test_row_delays_clip_to_the_image_and_give_no_delay_without_a_row() -> None:
    got = row_delays([-3.0, 0.0, 62.5, 124.0, 200.0, np.nan], 125, 0.025)
    np.testing.assert_allclose(got, [0.0, 0.0, 62.5 * 0.0002, 124 * 0.0002, 124 * 0.0002, 0.0],
                               rtol=0, atol=1e-15)


@pytest.mark.parametrize("value", [True, "0.03", -0.001, 0.25, float("nan")])
def test_readout_option_refuses_what_is_not_a_readout_time(value: object) -> None:
    with pytest.raises(InputFormatError, match="rolling_shutter_s"):
        readout_option(value)


def test_readout_option_takes_seconds() -> None:
    assert readout_option(0) == 0.0 and readout_option(0.03) == 0.03


def test_each_point_lands_on_the_row_whose_time_it_takes() -> None:
    # A camera 0.27 m ahead of a lidar, looking along its x; the car at 8 m/s turning at
    # 0.3 rad/s, a 40 ms readout over 375 rows. A static point is imaged on the row v whose
    # exposure, v * readout / H after the image's time, sees it there: the fixed point of
    # t -> row(exp(-t xi) p) * readout / H, found here by brentq point by point.
    H, readout = 375, 0.04
    fx = fy = 700.0
    cx, cy = 620.0, 187.0
    T_cam_lidar = se3.make_transform(np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0],
                                               [1.0, 0.0, 0.0]]), [0.0, -0.08, -0.27])
    twist = np.array([8.0, 0.0, 0.0, 0.0, 0.0, 0.3])
    rng = np.random.default_rng(0)
    P = np.column_stack([rng.uniform(4.0, 40.0, 300), rng.uniform(-8.0, 8.0, 300),
                         rng.uniform(-1.7, 2.0, 300)])

    def project(p: np.ndarray) -> np.ndarray:
        Pc = se3.transform_points(T_cam_lidar, p)
        return np.column_stack([fx * Pc[:, 0] / Pc[:, 2] + cx, fy * Pc[:, 1] / Pc[:, 2] + cy])

    uv0 = project(P)
    inside = (uv0[:, 1] > 5) & (uv0[:, 1] < H - 6) & (np.abs(uv0[:, 0] - cx) < cx)
    P = P[inside]
    got = points_at_row_times(P, twist, lambda p: project(p)[:, 1], H, readout)
    for p, g in zip(P, got, strict=True):
        t = brentq(lambda t, p=p: project(move_by_twist(p[None], twist, t))[0, 1] * readout / H
                   - t, 0.0, readout, xtol=1e-15)
        want = move_by_twist(p[None], twist, t)[0]
        np.testing.assert_allclose(project(g[None]), project(want[None]), rtol=0, atol=1e-6)
    # and the correction is not small: points move by decimetres in up to 40 ms at 8 m/s,
    # never more than the readout's motion
    shift = np.linalg.norm(got - P, axis=1)
    assert shift.max() > 0.2
    assert np.all(shift <= readout * (8.0 + 0.3 * np.linalg.norm(P, axis=1)))
