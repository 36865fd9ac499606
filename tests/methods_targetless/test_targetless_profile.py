"""The profile search shared by the clock offset and the readout, on a profile known exactly:
the "cost" of a value is the value itself and the "pose search" scores it on a parabola."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from camlidar.errors import CalibrationError
from camlidar.methods.targetless_profile import fit_profile


def _parabola(peak: float) -> Any:
    def refine(value: Any, T0: Any) -> tuple[Any, float, int]:
        return T0, -(float(value) - peak) ** 2, 1
    return refine


def _fit(peak: float, grid: Any, start: int, **kw: Any) -> Any:
    return fit_profile(lambda x, _T: x, np.eye(4), grid, start,
                       _parabola(peak), "estimate_x", "x", "x_bound_s", **kw)


def test_the_peak_is_found_between_grid_points() -> None:
    fit = _fit(0.0123, np.linspace(-0.05, 0.05, 9), 4)
    assert fit.value_s == pytest.approx(0.0123, abs=2e-4)
    assert fit.evaluations == len(fit.profile) and fit.evaluations > 9


def test_a_peak_beyond_the_grid_grows_it_up_to_its_limit() -> None:
    grid = np.linspace(-0.05, 0.05, 9)
    with pytest.raises(CalibrationError, match=r"highest at the search bound \(\+50 ms\); the x "
                                               "may be larger: raise x_bound_s; or the pose it "
                                               "was profiled from is far off"):
        _fit(0.07, grid, 4)
    grown = _fit(0.07, grid, 4, limits=(-0.05, 0.15))
    assert grown.value_s == pytest.approx(0.07, abs=2e-4)
    # two points added above (62.5 and 75 ms), none below
    assert sorted(v for v, _ in grown.profile)[:9] == pytest.approx(list(grid))
    with pytest.raises(CalibrationError, match=r"search bound \(\+60 ms\)"):
        _fit(0.07, grid, 4, limits=(-0.05, 0.06))


def test_an_open_lower_bound_is_an_answer() -> None:
    grid = np.linspace(0.0, 0.1, 9)
    with pytest.raises(CalibrationError, match=r"search bound \(\+0 ms\)"):
        _fit(-0.01, grid, 0)
    fit = _fit(-0.01, grid, 0, open_low=True)
    assert 0.0 <= fit.value_s < 3e-4
