"""Options init_uncertainty (a rough initial guess sizes the global stage), rough_guess_check
(the default: a rotation grid that outscores the plain search's result adds that box's
starts) and min_overlap."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from camlidar.costs.scan_image_cost import HistogramCost
from camlidar.data.extrinsic import Extrinsic
from camlidar.data.result import CalibrationResult
from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.methods.registry import get_method, resolve_config
from camlidar.sim.spinning_lidar import simulate_spinning_lidar


@pytest.fixture(scope="module")
def garage():  # type: ignore[no-untyped-def]
    return simulate_spinning_lidar(1, scene="garage", n_scans=6, width=414, height=125)


def _rough_guess(T_true: np.ndarray) -> CalibrationResult:
    # A tape-measure guess: 10 cm off on every axis and turned 10 deg about the camera's
    # vertical axis (yaw).
    T0 = se3.se3_exp(np.r_[0.1, -0.1, 0.1, 0.0, np.radians(10.0), 0.0]) @ T_true
    return CalibrationResult("guess", (Extrinsic(T0, "cam0", "lidar"),))


def _errors(T: np.ndarray, T_true: np.ndarray) -> tuple[float, float]:
    d = se3.se3_log(T @ se3.inverse(T_true))
    return float(np.degrees(np.linalg.norm(d[3:]))), float(np.linalg.norm(d[:3]))


@pytest.fixture(scope="module")
def runs(garage):  # type: ignore[no-untyped-def]
    """From the rough guess: the plain search (rough_guess_check off, the default before
    it), the default and init_uncertainty=[20, 10]; the plain run's histogram costs are kept
    to check their vote floor."""
    import camlidar.methods.targetless_costs as tc

    m = get_method("mi")
    init = _rough_guess(garage.truth.primary.T)
    built: list[Any] = []
    real = tc.make_cost

    def keep(*args: Any, **kwargs: Any) -> Any:
        c = real(*args, **kwargs)
        built.append(c)
        return c

    mp = pytest.MonkeyPatch()
    mp.setattr(tc, "make_cost", keep)
    try:
        plain = m.calibrate(
            garage.observations,
            resolve_config(m, {"covariance": False, "rough_guess_check": False}),
            init,
        )
    finally:
        mp.undo()
    default = m.calibrate(garage.observations, resolve_config(m, {"covariance": False}), init)
    cfg = resolve_config(m, {"covariance": False, "init_uncertainty": [20.0, 10.0]})
    stated = m.calibrate(garage.observations, cfg, init)
    return init, plain, default, stated, built


def test_options_are_checked(garage) -> None:  # type: ignore[no-untyped-def]
    m = get_method("mi")
    obs = garage.observations
    for bad in ([20.0], [0.0, 10.0], [20.0, -1.0], [20.0, float("nan")], [True, 10.0],
                ["20", 10.0], [150.0, 10.0], [20.0, 45.0]):
        with pytest.raises(InputFormatError, match="init_uncertainty"):
            m.calibrate(obs, resolve_config(m, {"init_uncertainty": bad}), None)
    with pytest.raises(InputFormatError, match="init_uncertainty"):
        resolve_config(m, {"init_uncertainty": "20,10"})
    with pytest.raises(InputFormatError, match="rough_guess_check"):
        resolve_config(m, {"rough_guess_check": "yes"})
    with pytest.raises(InputFormatError, match="rough_guess_check"):
        get_method("edge").calibrate(obs, {**resolve_config(get_method("edge"), None),
                                           "rough_guess_check": 1}, None)
    for bad_f in (1.0, -0.1, 2):
        with pytest.raises(InputFormatError, match="min_overlap"):
            m.calibrate(obs, resolve_config(m, {"min_overlap": bad_f}), None)
    with pytest.raises(InputFormatError, match="min_overlap"):
        resolve_config(m, {"min_overlap": True})


def test_spread_turns_the_guess_by_the_stated_angle_about_each_axis() -> None:
    from camlidar.methods.targetless_starts import global_spread
    from camlidar.optim.pose_search import PoseChart

    assert global_spread(None) == []
    S = global_spread((0.2, np.radians(10.0)))
    assert len(S) == 6
    T0 = se3.se3_exp(np.r_[0.1, 0.2, -0.3, 0.1, -0.2, 0.3])
    chart = PoseChart(T0)
    turns = set()
    for s in S:
        d = se3.se3_log(chart.transform(s) @ se3.inverse(T0))
        assert np.allclose(d[:3], 0.0, atol=1e-12)
        u = d[3:] / np.radians(10.0)  # a unit vector along one rig axis, either sign
        k = int(np.argmax(np.abs(u)))
        assert np.allclose(np.abs(u), np.eye(3)[k], atol=1e-9)
        turns.add((k, float(np.sign(u[k]))))
    assert turns == {(k, sg) for k in range(3) for sg in (-1.0, 1.0)}


def test_rotation_grid_starts_take_the_best_separate_hills() -> None:
    from camlidar.methods.targetless_starts import grid_starts, rotation_grid

    assert rotation_grid(None).shape == (0, 6)
    grid = rotation_grid((0.2, np.radians(9.0)))
    # 7 angles per axis over -9..9 deg (0.1 deg units), the guess itself left out.
    assert grid.shape == (7**3 - 1, 6)
    assert np.all(grid[:, :3] == 0.0) and np.isclose(np.abs(grid[:, 3:]).max(), 90.0)
    assert not np.any(np.all(grid == 0.0, axis=1))
    # Two hills: the best grid point, its neighbour (one step away: skipped), a second hill
    # and a point scored -inf (never taken).
    step = 30.0
    peak_a, peak_b = np.r_[0, 0, 0, 30.0, -60.0, 90.0], np.r_[0, 0, 0, -90.0, 30.0, 0.0]
    scores = np.maximum(-np.linalg.norm(grid - peak_a, axis=1),
                        -np.linalg.norm(grid - peak_b, axis=1) - 5.0)
    scores[np.all(grid == np.r_[0, 0, 0, 90.0, 90.0, 90.0], axis=1)] = -np.inf
    starts = grid_starts(grid, scores, count=2)
    assert len(starts) == 2
    assert np.allclose(starts[0], peak_a) and np.allclose(starts[1], peak_b)
    more = grid_starts(grid, scores, count=400)
    taken = np.array(more)
    gaps = np.abs(taken[:, None, 3:] - taken[None, :, 3:]).max(axis=2) + np.eye(len(more)) * 1e9
    assert gaps.min() > step  # no two starts are grid neighbours
    assert not any(np.allclose(t, np.r_[0, 0, 0, 90.0, 90.0, 90.0]) for t in more)


def test_stated_uncertainty_recovers_a_10_deg_yaw_guess(garage, runs) -> None:  # type: ignore[no-untyped-def]
    _, plain, _, stated, _ = runs
    T_true = garage.truth.primary.T
    rot, _ = _errors(plain.primary.T, T_true)
    assert rot > 2.0, rot  # the plain search's starts do not reach the basin from 10 deg yaw
    rot, trans = _errors(stated.primary.T, T_true)
    assert rot < 0.1 and trans < 0.01, (rot, trans)
    # Nine more starts for each global stage (the own and the edge stage): six turns about
    # the axes and the three best separate points of the rotation grid; all nine search the
    # coarsest level, the three best of them go on and become candidates.
    stages = [c["stage"] for c in stated.diagnostics["global_candidates"]]
    assert stages == ["mi"] * 4 + ["edge"] * 6, stages
    assert stated.diagnostics["spread_starts_dropped"] == 12
    assert plain.diagnostics["spread_starts_dropped"] == 0
    assert len(plain.diagnostics["global_candidates"]) == 4
    # The search region holds the stated box's corner (sqrt(3) x 10 deg) with a quarter to
    # spare; 20 cm x sqrt(3) x 1.25 stays inside the default 50 cm.
    assert stated.diagnostics["search_bounds_cm_deg"] == [50.0, 21.65]
    assert plain.diagnostics["search_bounds_cm_deg"] == [50.0, 15.0]
    assert "rough_guess_check" not in stated.diagnostics  # stated: nothing to check


def test_default_checks_a_rough_guess_and_searches_it_as_stated(garage, runs) -> None:  # type: ignore[no-untyped-def]
    """The plain search ends at a false peak; a rotation grid over +-10 deg outscores it on
    the coarsest level, so the stated [20, 10]'s extra starts are searched too."""
    _, plain, default, _, _ = runs
    check = default.diagnostics["rough_guess_check"]
    assert check["rough"] is True and check["grid_best"] > check["search_best"], check
    # the best grid rotation: 10 deg about one axis (or combined), from a 10 deg yaw guess
    assert 9.9 < check["best_grid_rotation_deg"] < 17.4, check
    assert "looked rough" in default.diagnostics["note"]
    assert "note" not in plain.diagnostics
    rot, trans = _errors(default.primary.T, garage.truth.primary.T)
    assert rot < 0.1 and trans < 0.01, (rot, trans)
    # the plain search's four candidates, then three raced starts in each of the two stages
    stages = [c["stage"] for c in default.diagnostics["global_candidates"]]
    assert default.diagnostics["global_candidates"][:4] == plain.diagnostics["global_candidates"]
    assert stages[4:] == ["mi"] * 3 + ["edge"] * 3, stages
    assert default.diagnostics["spread_starts_dropped"] == 12
    assert default.diagnostics["search_bounds_cm_deg"] == [50.0, 21.65]


def test_default_keeps_the_plain_result_for_a_good_guess(garage) -> None:  # type: ignore[no-untyped-def]
    """A guess 2 cm / 1 deg off: the plain search's result outscores every grid rotation,
    so it stands, bit for bit the same as with the check off."""
    m = get_method("mi")
    T_true = garage.truth.primary.T
    T0 = se3.se3_exp(np.r_[0.02, -0.01, 0.01, np.radians([1.0, -0.5, 0.5])]) @ T_true
    init = CalibrationResult("guess", (Extrinsic(T0, "cam0", "lidar"),))
    # a cheaper run: the own stage only
    over = {"covariance": False, "coarse_statistic": "own"}
    checked = m.calibrate(garage.observations, resolve_config(m, over), init)
    plain = m.calibrate(garage.observations,
                        resolve_config(m, {**over, "rough_guess_check": False}), init)
    check = checked.diagnostics["rough_guess_check"]
    assert check["rough"] is False and check["search_best"] >= check["grid_best"], check
    assert "note" not in checked.diagnostics
    assert "rough_guess_check" not in plain.diagnostics
    assert np.array_equal(checked.primary.T, plain.primary.T)
    assert checked.diagnostics["global_candidates"] == plain.diagnostics["global_candidates"]
    assert checked.diagnostics["search_bounds_cm_deg"] == [50.0, 15.0]
    rot, trans = _errors(checked.primary.T, T_true)
    assert rot < 0.1 and trans < 0.01, (rot, trans)


def test_histogram_candidates_keep_a_quarter_of_the_guess_votes(runs) -> None:  # type: ignore[no-untyped-def]
    init, _, _, _, built = runs
    T0 = init.primary.T
    hist = [c for c in built if isinstance(c, HistogramCost)]
    assert hist
    for c in hist:
        assert c.min_votes == int(np.ceil(0.25 * c.votes(T0)))
    c = hist[-1]
    # Turned 16 deg about its x axis, the camera sees past most of the scan: 14 % of the
    # guess's votes, under the floor.
    T_up = se3.se3_exp(np.r_[0.0, 0.0, 0.0, np.radians(-16.0), 0.0, 0.0]) @ T0
    v = c.votes(T_up)
    assert 10 <= v < c.min_votes, (v, c.min_votes)
    floor = c.min_votes
    assert np.isneginf(c(T_up[None])[0]) and np.isfinite(c(T0[None])[0])
    c.min_votes = 10  # the statistic's own floor (min_overlap=0) scores it
    assert np.isfinite(c(T_up[None])[0])
    c.min_votes = floor


def test_a_raced_start_that_is_kept_follows_its_path(garage, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """All nine spread starts kept: the race (to 2-unit steps, then on from there) gives the
    same bits as searching each start straight through (no race: a race step above the
    starting step)."""
    import camlidar.methods.targetless_global as tg

    m = get_method("mi")
    # a cheaper run: the own stage only, one blur level fewer
    cfg = resolve_config(m, {"covariance": False, "init_uncertainty": [20.0, 10.0],
                             "coarse_statistic": "own", "blur_levels_px": [1.0, 0.0]})
    init = _rough_guess(garage.truth.primary.T)
    monkeypatch.setattr(tg, "SPREAD_KEEP", 9)
    raced = m.calibrate(garage.observations, cfg, init)
    monkeypatch.setattr(tg, "RACE_STEP", 1e9)
    straight = m.calibrate(garage.observations, cfg, init)
    assert raced.diagnostics["spread_starts_dropped"] == 0
    assert np.array_equal(raced.primary.T, straight.primary.T)
    assert raced.diagnostics["global_candidates"] == straight.diagnostics["global_candidates"]


def test_rough_guess_check_does_not_run_on_few_frames(garage) -> None:  # type: ignore[no-untyped-def]
    """On 4 frames or fewer the check is skipped (the statistic prefers wrong poses there),
    so the result is the plain search's, bit for bit, and the diagnostics say why."""
    m = get_method("mi")
    obs = garage.observations.subset(frames=[0, 1, 2, 3])
    init = _rough_guess(garage.truth.primary.T)
    over = {"covariance": False, "coarse_statistic": "own", "blur_levels_px": [1.0, 0.0]}
    checked = m.calibrate(obs, resolve_config(m, over), init)
    plain = m.calibrate(obs, resolve_config(m, {**over, "rough_guess_check": False}), init)
    assert checked.diagnostics["rough_guess_check"] == {
        "rough": False, "skipped": "4 frames (runs on more than 4)"}
    assert np.array_equal(checked.primary.T, plain.primary.T)
    assert "rough_guess_check" not in plain.diagnostics
