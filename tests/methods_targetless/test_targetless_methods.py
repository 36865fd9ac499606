"""mi / chi2 / nid / edge on the spinning-lidar simulation; rigs; CRLB; typed errors."""

from __future__ import annotations

import numpy as np
import pytest

from camlidar.data.extrinsic import Extrinsic
from camlidar.data.result import CalibrationResult
from camlidar.errors import InputFormatError, InsufficientDataError
from camlidar.geometry import se3
from camlidar.methods.registry import get_method, resolve_config
from camlidar.sim.spinning_lidar import simulate_spinning_lidar


@pytest.fixture(scope="module")
def garage():  # type: ignore[no-untyped-def]
    # Near walls and furniture: translation is observable from a handful of scans.
    return simulate_spinning_lidar(1, scene="garage", n_scans=6, width=414, height=125)


def _errors(result: CalibrationResult, truth: CalibrationResult) -> tuple[float, float]:
    e = result.primary
    T_true = truth.get(e.parent, e.child).T
    d = se3.se3_log(e.T @ se3.inverse(T_true))
    return float(np.degrees(np.linalg.norm(d[3:]))), float(np.linalg.norm(e.t - T_true[:3, 3]))


@pytest.mark.parametrize("name", ["mi", "nid"])
def test_recovers_garage_extrinsic(garage, name: str) -> None:  # type: ignore[no-untyped-def]
    nominal_err = _errors(
        CalibrationResult("n", (Extrinsic(garage.observations.nominal, "cam0", "lidar"),)),
        garage.truth,
    )
    assert nominal_err[0] > 1.5 and nominal_err[1] > 0.04  # starts 5 cm / 2 deg away
    m = get_method(name)
    res = m.calibrate(garage.observations, resolve_config(m, {}), None)
    rot, trans = _errors(res, garage.truth)
    assert rot < 0.2 and trans < 0.02, (rot, trans)
    cov = res.primary.covariance
    assert cov is not None and np.all(np.linalg.eigvalsh(cov) > 0)
    sig = res.primary.sigma()
    assert sig is not None and np.all(sig[:3] < 0.05) and np.all(sig[3:] < np.radians(0.5))
    # Neighbouring votes are correlated: the reported covariance is wider than the CRLB.
    assert res.diagnostics["covariance_inflation"] > 1.0
    assert res.diagnostics["pairs"] == 6
    # Multi-start: the own stage and three edge starts (initial guess, own result, one random);
    # on the simulator the edge score is misled by the textures and the own candidate wins.
    cands = res.diagnostics["global_candidates"]
    assert [c["stage"] for c in cands] == [name, "edge", "edge", "edge"]
    assert max(cands, key=lambda c: c["score"]) is cands[0]


def test_multi_start_changes_nothing_when_the_own_candidate_wins(garage) -> None:  # type: ignore[no-untyped-def]
    m = get_method("nid")
    own = m.calibrate(garage.observations, resolve_config(m, {"coarse_statistic": "own"}), None)
    both = m.calibrate(garage.observations, resolve_config(m, {}), None)
    assert len(own.diagnostics["global_candidates"]) == 1
    assert np.array_equal(own.primary.T, both.primary.T)


def test_coarse_statistic_option_lists_the_global_stages() -> None:
    from camlidar.methods.targetless_options import default_config
    from camlidar.methods.targetless_starts import global_stages

    cfg = default_config("mi")
    stages = global_stages("mi", {**cfg, "coarse_statistic": "own, edge,mi"})
    assert [s for s, _ in stages] == ["mi", "edge"]
    assert stages[0][1]["coarse_statistic"] == "own, edge,mi"  # this run's own options
    assert stages[1][1]["blur_levels_px"] == default_config("edge")["blur_levels_px"]
    assert [s for s, _ in global_stages("nid", {**cfg, "coarse_statistic": ""})] == ["nid"]
    assert [s for s, _ in global_stages("nid", {**cfg, "coarse_statistic": "edge"})] == ["edge"]
    with pytest.raises(InputFormatError, match="coarse_statistic"):
        global_stages("mi", {**cfg, "coarse_statistic": "own,sift"})


def test_polish_leaves_a_candidate_of_another_basin_alone() -> None:
    from camlidar.methods.targetless_global import polish_candidate

    calls: list[int] = []

    def bowl(T: np.ndarray) -> np.ndarray:  # peak 3 cm along x from the identity
        T = np.asarray(T).reshape(-1, 4, 4)
        calls.append(T.shape[0])
        return 1.0 - np.abs(T[:, 0, 3] - 0.03)

    T0 = np.eye(4)
    same, n = polish_candidate(bowl, T0, best=3.0)  # 0.97 < half of 3: not polished
    assert n == 1 and sum(calls) == 1 and np.array_equal(same, T0)
    moved, n = polish_candidate(bowl, T0, best=1.0)
    assert n > 1 and abs(moved[0, 3] - 0.03) < 0.006  # 2 cm steps down to 0.5 cm


def test_rig_of_two_cameras_and_init() -> None:
    ds = simulate_spinning_lidar(2, scene="garage", n_scans=4, cameras=2, width=414, height=125)
    m = get_method("chi2")
    init = CalibrationResult("guess", (Extrinsic(ds.observations.nominal, "cam0", "lidar"),))
    res = m.calibrate(ds.observations, resolve_config(m, {"blur_levels_px": [2.0]}), init)
    assert [e.name for e in res.extrinsics] == ["T_cam0_lidar", "T_cam1_lidar"]
    for e in res.extrinsics:
        T_true = ds.truth.get(e.parent, e.child).T
        assert np.linalg.norm(e.t - T_true[:3, 3]) < 0.03
        assert se3.rotation_angle(e.R @ T_true[:3, :3].T) < np.radians(0.3)
    # The rig's known transform ties the two estimates exactly.
    T10 = res.extrinsics[1].T @ se3.inverse(res.extrinsics[0].T)
    assert np.allclose(T10, ds.observations.T_cam_rig[1], atol=1e-9)


def test_typed_errors(garage) -> None:  # type: ignore[no-untyped-def]
    m = get_method("mi")
    obs = garage.observations
    no_nominal = type(obs)(obs.cameras, obs.T_cam_rig, obs.frames, obs.lidar_frame, None)
    with pytest.raises(InsufficientDataError, match="initial guess"):
        m.calibrate(no_nominal, resolve_config(m, {}), None)
    with pytest.raises(InputFormatError, match="scan-image"):
        m.calibrate(object(), resolve_config(m, {}), None)
    with pytest.raises(InputFormatError, match="optimizer"):
        m.calibrate(obs, resolve_config(m, {"optimizer": "lbfgs"}), None)
    with pytest.raises(InputFormatError, match="contrast_px"):
        m.calibrate(obs, resolve_config(m, {"contrast_px": -1.0}), None)
    with pytest.raises(InputFormatError, match="coarse_statistic"):
        m.calibrate(obs, resolve_config(m, {"coarse_statistic": "sift"}), None)
    with pytest.raises(InputFormatError, match="a frame index repeats"):
        m.calibrate(obs, resolve_config(m, {"frames": "0,1,0"}), None)
    for bad, words in (({"global_step_cm": 0.0}, "global_step_cm"),
                       ({"fov_margin_deg": -5.0}, "fov_margin_deg"),
                       ({"seed": -1}, r"'seed' of 'mi': expected a value in \[0, inf\)"),
                       ({"peak_fit_half_width": 3.0},
                        r"'peak_fit_half_width' of 'mi': expected a value in \[0.5, 2.5\]"),
                       ({"peak_fit_half_width": 0.25}, "peak_fit_half_width"),
                       ({"peak_fit_agree_units": -0.1}, "peak_fit_agree_units"),
                       ({"contrast_px": float("nan")}, "'contrast_px' of 'mi' is NaN"),
                       ({"blur_levels_px": [1.0, 1e7]}, "each blur 0 .. 100 px")):
        with pytest.raises(InputFormatError, match=words):
            m.calibrate(obs, resolve_config(m, bad), None)
    # Every point behind the cameras: nothing to match, a clear error, not a NaN result.
    from camlidar.data.scan_image import ScanImageFrame
    from camlidar.data.sensors import PointCloud

    frames = []
    for fr in obs.frames:
        keep = fr.cloud.xyz[:, 0] < -1.0  # behind the forward-looking camera
        frames.append(
            ScanImageFrame(
                PointCloud(fr.cloud.xyz[keep], fr.cloud.intensity[keep]), fr.images, fr.label
            )
        )
    behind = type(obs)(obs.cameras, obs.T_cam_rig, tuple(frames), obs.lidar_frame, obs.nominal)
    with pytest.raises(InsufficientDataError, match="no lidar point"):
        m.calibrate(behind, resolve_config(m, {"fov_margin_deg": 0.0}), None)


def test_edge_on_clouds_without_reflectivity_reports_no_covariance_and_why(garage) -> None:  # type: ignore[no-untyped-def]
    """The CRLB is the reflectivity-grey histogram model's: without reflectivity there is
    none, and the result says why instead of a covariance of nothing."""
    import dataclasses

    obs = garage.observations
    bare = dataclasses.replace(obs, frames=tuple(
        dataclasses.replace(fr, cloud=dataclasses.replace(fr.cloud, intensity=None))
        for fr in obs.frames))
    m = get_method("edge")
    res = m.calibrate(bare, resolve_config(m, {"restarts": 0}), None)
    assert res.primary.covariance is None
    assert res.diagnostics["covariance"].startswith("none: the clouds carry no reflectivity")
    assert "sigma_mm" not in res.diagnostics
    # with reflectivity the same method reports the model's covariance
    with_refl = m.calibrate(obs, resolve_config(m, {"restarts": 0}), None)
    assert with_refl.primary.covariance is not None
    assert np.all(np.linalg.eigvalsh(with_refl.primary.covariance) > 0)


def test_no_depth_edges_skips_the_edge_start_and_says_so(garage, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    import camlidar.methods.targetless_costs as tc

    real = tc.make_cost

    def no_edges(statistic, *args, **kwargs):  # type: ignore[no-untyped-def]
        if statistic == "edge":
            raise InsufficientDataError("only 3 lidar points on range discontinuities")
        return real(statistic, *args, **kwargs)

    monkeypatch.setattr(tc, "make_cost", no_edges)
    m = get_method("nid")
    res = m.calibrate(garage.observations, resolve_config(m, {"covariance": False}), None)
    assert [c["stage"] for c in res.diagnostics["global_candidates"]] == ["nid"]
    assert "edge stage skipped: only 3" in res.diagnostics["global_stages_skipped"][0]
    rot, trans = _errors(res, garage.truth)
    assert rot < 0.2 and trans < 0.02, (rot, trans)
    # Asked for the edge stage alone, the same data is an error, not a silent change.
    with pytest.raises(InsufficientDataError, match="range discontinuities"):
        m.calibrate(garage.observations, resolve_config(m, {"coarse_statistic": "edge"}), None)


def test_final_search_climbs_past_where_the_ascent_stops() -> None:
    # A 10-scan street: the ascent's 1 cm / 0.1 deg differences stop on the ridge of the
    # coupled translation-down / pitch direction, below the truth's score, 0.02 deg off in
    # pitch; the final sub-unit compass search climbs past the truth's score, to within
    # 0.01 deg / 1 mm of it.
    from camlidar.costs.scan_image_cost import prepare_pairs
    from camlidar.methods.targetless import make_cost, reflectivity_contrast_observations
    from camlidar.sim.spinning_lidar import draw_spinning_lidar, spinning_lidar_scene

    scene = spinning_lidar_scene(10000, scene="street", n_scans=10, width=414, height=125)
    ds = draw_spinning_lidar(scene, 1)
    obs, T_true = ds.observations, ds.truth.primary.T
    m = get_method("mi")
    with pytest.raises(InputFormatError, match="final_step"):
        m.calibrate(obs, resolve_config(m, {"final_step": 2.0}), None)
    res = m.calibrate(obs, resolve_config(m, {}), None)
    stopped = m.calibrate(obs, resolve_config(m, {"final_step": 0.0}), None)
    pairs = prepare_pairs(reflectivity_contrast_observations(obs, m.defaults), obs.nominal)
    cost = make_cost("mi", pairs, m.defaults, 0.0)
    scores = cost(np.stack([res.primary.T, stopped.primary.T, T_true]))
    assert scores[0] > scores[2] > scores[1], scores
    e = se3.se3_log(res.primary.T @ se3.inverse(T_true))
    e0 = se3.se3_log(stopped.primary.T @ se3.inverse(T_true))
    assert abs(np.degrees(e[3])) < 0.012 < abs(np.degrees(e0[3])), (e, e0)
    assert abs(e[1]) < 0.001 < abs(e0[1]), (e, e0)
